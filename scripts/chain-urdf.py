#!/usr/bin/env python3
"""Write a URDF of a serial chain of N revolute joints (a snake arm), for trying Funnel on
arms with many joints: `scripts/chain-urdf.py 30 > chain30.urdf`, then
`funnel simulate arm --urdf chain30.urdf --rate 500 --out chain30.mcap`."""
import sys

n = int(sys.argv[1]) if len(sys.argv) > 1 else 30
if not 1 <= n <= 200:
    sys.exit("chain-urdf.py: N is 1 to 200 joints")
link = 0.6 / n
out = [f'<?xml version="1.0"?>\n<robot name="chain{n}">', '  <link name="base_link"/>']
for i in range(n):
    out.append(f'  <link name="link{i + 1}"/>')
    parent = "base_link" if i == 0 else f"link{i}"
    # Alternate the axes so the chain reaches in 3-D.
    axis = ["0 0 1", "0 1 0", "1 0 0"][i % 3]
    z = 0.1 if i == 0 else link
    out.append(
        f'  <joint name="joint{i + 1}" type="revolute">\n'
        f'    <parent link="{parent}"/><child link="link{i + 1}"/>\n'
        f'    <origin xyz="0 0 {z:.4f}" rpy="0 0 0"/><axis xyz="{axis}"/>\n'
        f'    <limit lower="-1.5" upper="1.5" effort="10" velocity="2"/>\n'
        f'  </joint>'
    )
out.append('  <link name="tool0"/>')
out.append(
    f'  <joint name="tool_joint" type="fixed"><parent link="link{n}"/><child link="tool0"/>'
    f'<origin xyz="0 0 {link:.4f}" rpy="0 0 0"/></joint>'
)
out.append("</robot>")
print("\n".join(out))
