#!/usr/bin/env python3
"""Damage LeRobot datasets at random and count how `funnel info` and `funnel run` end on
each: exit 0 or 1 is fine (an answer or a clear error); a panic (101), an abort (signal)
or a time-out is a bug. Each round copies one dataset, damages one of its files (flipped,
zeroed, truncated, duplicated or inserted bytes, or a huge length), and runs both commands
on the copy; the source is checked byte for byte at the end.

usage: scripts/damage-datasets.py FUNNEL_BINARY COUNT DATASET...
"""
import collections, hashlib, os, random, shutil, subprocess, sys, tempfile


def damage(b, rng):
    b = bytearray(b)
    for _ in range(rng.randint(1, 3)):
        if not b:
            b.append(0)
        at = rng.randrange(len(b))
        kind = rng.randrange(6)
        if kind == 0:  # flip bits
            b[at] ^= 1 << rng.randrange(8)
        elif kind == 1:  # a random byte
            b[at] = rng.randrange(256)
        elif kind == 2:  # zero a run
            n = rng.randint(1, 64)
            b[at:at + n] = bytes(len(b[at:at + n]))
        elif kind == 3:  # truncate
            del b[at:]
        elif kind == 4:  # duplicate a run
            n = rng.randint(1, 64)
            b[at:at] = b[at:at + n]
        else:  # a huge length
            v = rng.randrange(1 << 31, 1 << 32).to_bytes(4, "little")
            b[at:at + 4] = v[:len(b[at:at + 4])]
    return bytes(b)


def tree_hash(root):
    h = hashlib.sha256()
    for d, _, files in sorted(os.walk(root)):
        for f in sorted(files):
            p = os.path.join(d, f)
            h.update(p.encode())
            with open(p, "rb") as fh:
                h.update(fh.read())
    return h.hexdigest()


def main():
    binary, count, roots = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
    rng = random.Random(2026)
    before = {r: tree_hash(r) for r in roots}
    outcomes = collections.Counter()
    worst = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(count):
            src = roots[i % len(roots)]
            copy = os.path.join(tmp, "ds")
            shutil.rmtree(copy, ignore_errors=True)
            shutil.copytree(src, copy)
            files = sorted(os.path.join(d, f) for d, _, fs in os.walk(copy) for f in fs)
            # Most rounds damage a Parquet file: that is where a reader can go wrong.
            parquet = [f for f in files if f.endswith(".parquet")]
            target = rng.choice(parquet if parquet and rng.random() < 0.8 else files)
            with open(target, "rb") as f:
                data = damage(f.read(), rng)
            with open(target, "wb") as f:
                f.write(data)
            for cmd in (["info", copy], ["run", copy, "--particles", "20", "--no-save"]):
                try:
                    r = subprocess.run([binary] + cmd, capture_output=True, timeout=120)
                    code = r.returncode
                    err = r.stderr.decode(errors="replace")
                except subprocess.TimeoutExpired:
                    code, err = "timeout", ""
                kind = ("ok" if code == 0 else "error" if code == 1
                        else "panic" if code == 101 else f"signal/exit {code}")
                outcomes[(cmd[0], kind)] += 1
                if kind not in ("ok", "error") and len(worst) < 5:
                    worst.append((src, os.path.relpath(target, copy), cmd[0], kind, err[-400:]))
    for (cmd, kind), n in sorted(outcomes.items()):
        print(f"{cmd:5} {kind:16} {n}")
    for w in worst:
        print("example:", w)
    changed = [r for r in roots if tree_hash(r) != before[r]]
    bad = sum(n for (c, k), n in outcomes.items() if k not in ("ok", "error"))
    print(f"{count} damaged datasets, {2 * count} runs, {bad} panics, aborts or time-outs; "
          f"sources changed: {len(changed)}")
    sys.exit(1 if bad or changed else 0)


main()
