#!/usr/bin/env python3
"""What pabopto2bsdf put in an SIR file: per incident node, its direction, its own
hemispherical total (vtotal, the sum of its lobes' volumes), its lobe count and largest lobe;
and the header's BSDFMIN floor (with pi * BSDFMIN, the total of a direction where only the
floor is left) and BSDFSPEC extrapolation lobe.

The layout is Radiance's BSDF_RBFmesh (bsdfrep.c; ../shared/reference/radiance-pipeline.md
section 3.10): a text header, then big-endian nodes with Radiance's own float encoding (a 4-byte
mantissa and a 1-byte exponent).

    scripts/sir-nodes.py target/bench/iso6/rf.sir
"""

import math
import sys


class Reader:
    def __init__(self, data: bytes, at: int):
        self.data = data
        self.at = at

    def int(self, n: int) -> int:
        v = int.from_bytes(self.data[self.at : self.at + n], "big", signed=True)
        self.at += n
        return v

    def flt(self) -> float:
        m = self.int(4)
        e = self.int(1)
        return 0.0 if m == 0 else (m + 0.5) / (2**31 - 1) * 2.0**e


def main(path: str) -> None:
    data = open(path, "rb").read()
    end = data.index(b"\n\n") + 2
    header = data[:end].decode(errors="replace").splitlines()
    r = Reader(data, end)
    if r.int(2) != 0x5A3C:
        sys.exit(f"{path}: not a BSDF_RBFmesh file (bad magic number)")
    print(f"{path}")
    for line in header:
        if line.startswith(("SYMMETRY=", "BSDFMIN=", "BSDFSPEC=", "IO_SIDES=")):
            print(f"  {line}")
            if line.startswith("BSDFMIN="):
                floor = float(line.split("=")[1])
                print(f"  pi * BSDFMIN = {math.pi * floor:.4f}")
    print("  theta_in  phi_in  vtotal  lobes  largest lobe radius (deg)")
    while True:
        ordinal = r.int(4)
        if ordinal < 0:
            break
        x, y, z = r.flt(), r.flt(), r.flt()
        vtotal = r.flt()
        lobes = r.int(4)
        largest = 0.0
        for _ in range(lobes):
            r.flt()  # peak
            r.int(2)  # chroma
            crad = r.int(2)
            r.int(2)  # gx
            r.int(2)  # gy
            largest = max(largest, (crad + 0.5) * math.pi / 65536)
        theta = math.degrees(math.acos(min(1.0, abs(z))))
        phi = math.degrees(math.atan2(y, x)) % 360.0
        print(f"  {theta:8.1f}  {phi:6.1f}  {vtotal:.4f}  {lobes:5d}  {math.degrees(largest):.1f}")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: scripts/sir-nodes.py FILE.sir")
    main(sys.argv[1])
