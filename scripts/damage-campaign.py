#!/usr/bin/env python3
"""Damage logs at random (byte changes, deletions, insertions, huge length fields) and
count how `funnel info` and `funnel run` end on each: exit 0 or 1 is fine (an answer or
a clear error); a panic (101) or an abort (signal) is a bug.

usage: scripts/damage-campaign.py FUNNEL_BINARY COUNT LOG...
"""
import os, random, subprocess, sys, tempfile, collections

def damage(b, rng):
    b = bytearray(b)
    for _ in range(rng.randint(1, 3)):
        at = rng.randrange(len(b))
        kind = rng.randrange(4)
        if kind == 0:
            b[at] = rng.randrange(256)
        elif kind == 1:
            del b[at:at + rng.randint(1, 15)]
        elif kind == 2:
            b[at:at] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 15)))
        else:
            v = rng.randrange(1 << 32, 1 << 64).to_bytes(8, "little")
            b[at:at + 8] = v[:len(b[at:at + 8])]
        if not b:
            b.append(0)
    return bytes(b)

def main():
    binary, count, logs = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
    rng = random.Random(2026)
    outcomes = collections.Counter()
    worst = []
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "damaged.mcap")
        for i in range(count):
            src = logs[i % len(logs)]
            with open(src, "rb") as f:
                data = damage(f.read(), rng)
            with open(path, "wb") as f:
                f.write(data)
            for cmd in (["info", path], ["run", path, "--particles", "20"]):
                r = subprocess.run([binary] + cmd, capture_output=True, timeout=120)
                code = r.returncode
                kind = "ok" if code == 0 else "error" if code == 1 else "panic" if code == 101 else f"signal/exit {code}"
                outcomes[(cmd[0], kind)] += 1
                if kind not in ("ok", "error") and len(worst) < 5:
                    worst.append((src, cmd[0], kind, r.stderr.decode(errors="replace")[-300:]))
    for (cmd, kind), n in sorted(outcomes.items()):
        print(f"{cmd:5} {kind:16} {n}")
    for w in worst:
        print("example:", w)
    bad = sum(n for (c, k), n in outcomes.items() if k not in ("ok", "error"))
    print(f"{count} damaged logs, {bad} panics or aborts")
    sys.exit(1 if bad else 0)

main()
