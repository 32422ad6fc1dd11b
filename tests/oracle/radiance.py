#!/usr/bin/env python3
"""Radiance as an oracle for gonio's tests and benchmarks, through the `pyradiance` wheel.

  radiance.py available             exit 0 when the wheel and checkBSDF can be used
  radiance.py checkbsdf FILE        run checkBSDF; print its table as JSON
  radiance.py totals FILE           read "theta phi R|T" lines on stdin; print one
                                    directional-hemispherical total per line, as Radiance's
                                    BSDF library computes it (SDdirectHemi)

Install the wheel with scripts/install-oracles.sh.
"""
import json
import os
import re
import subprocess
import sys


def radiance_dirs():
    import pyradiance

    root = os.path.dirname(pyradiance.__file__)
    return os.path.join(root, "bin"), os.path.join(root, "lib")


def checkbsdf(path):
    bindir, libdir = radiance_dirs()
    path = os.path.abspath(path)
    env = dict(os.environ, RAYPATH=os.pathsep.join([os.path.dirname(path), libdir]))
    proc = subprocess.run([os.path.join(bindir, "checkBSDF"), path], capture_output=True, text=True, env=env)
    out = {"status": proc.returncode, "stderr": proc.stderr.strip(), "components": {}, "reciprocity": {}}
    section = None
    for line in proc.stdout.splitlines():
        if line.startswith("Type:"):
            out["type"] = line.split(":", 1)[1].strip()
        if line.startswith("Component\tLambertian"):
            section = "totals"
            continue
        if line.startswith("Component\tReciprocity"):
            section = "reciprocity"
            continue
        m = re.match(r"^(Interior Refl|Exterior Refl|Int->Ext Trans|Ext->Int Trans|Transmission)\t(.*)$", line)
        if not m:
            continue
        label, rest = m.group(1), m.group(2)
        nums = re.findall(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?", rest)
        if section == "totals":
            # Lambertian X Y Z (%), Max. Tot. Dir (%), Min. Angle (deg)
            out["components"][label] = {"lambertian_y_pct": float(nums[1]), "max_total_pct": float(nums[3]), "min_angle_deg": float(nums[4])}
        elif section == "reciprocity":
            out["reciprocity"][label] = [float(x) for x in nums[:3]]
    return out


def totals(path):
    import pyradiance.bsdf as bsdf

    sd = bsdf.load_file(os.path.abspath(path))
    flags = {"R": bsdf.SAMPLE_R | bsdf.SAMPLE_DF | bsdf.SAMPLE_SP, "T": bsdf.SAMPLE_T | bsdf.SAMPLE_DF | bsdf.SAMPLE_SP}
    for line in sys.stdin:
        if not line.strip():
            continue
        theta, phi, kind = line.split()
        print(repr(bsdf.direct_hemi(sd, float(theta), float(phi), flags[kind])))


def main():
    cmd = sys.argv[1] if len(sys.argv) > 1 else ""
    if cmd == "available":
        bindir, _ = radiance_dirs()
        sys.exit(0 if os.access(os.path.join(bindir, "checkBSDF"), os.X_OK) else 1)
    elif cmd == "checkbsdf":
        print(json.dumps(checkbsdf(sys.argv[2])))
    elif cmd == "totals":
        totals(sys.argv[2])
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main()
