#!/usr/bin/env python3
"""Radiance as an oracle for gonio's tests and benchmarks, through the `pyradiance` wheel.

  radiance.py available             exit 0 when the wheel and checkBSDF can be used
  radiance.py checkbsdf FILE        run checkBSDF; print its table as JSON
  radiance.py totals FILE           read "theta phi R|T" lines on stdin; print one
                                    directional-hemispherical total per line, as Radiance's
                                    BSDF library computes it (SDdirectHemi)
  radiance.py through FILE          read "theta phi" lines on stdin (a view from the front side);
                                    print what Radiance's renderer passes straight through an
                                    aBSDF material made from FILE: rtrace with -ab 0 looking
                                    through the sample at a glow of radiance 1, one ray per line

Install the wheel with scripts/install-oracles.sh.
"""
import json
import math
import os
import re
import subprocess
import sys
import tempfile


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
            out["components"][label] = {"lambertian_y_pct": float(nums[1]), "lambertian_xyz_pct": [float(x) for x in nums[:3]], "max_total_pct": float(nums[3]), "min_angle_deg": float(nums[4])}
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


# The sample in z = 0, normal +z (Radiance's front on the measured side), up vector +y; behind it
# a glow of radiance 1 facing it. With -ab 0 and no light sources a view ray is carried on only by
# the through component aBSDF extracts, so the value returned is that component (0 if none).
THROUGH_SCENE = """void glow bright 0 0 4 1 1 1 0
bright polygon backdrop 0 0 12  -1000 -1000 -50  1000 -1000 -50  1000 1000 -50  -1000 1000 -50
void aBSDF fabric 5 {file} 0 1 0 . 0 0
fabric polygon sample 0 0 12  -100 -100 0  100 -100 0  100 100 0  -100 100 0
"""


def through(path):
    bindir, libdir = radiance_dirs()
    path = os.path.abspath(path)
    rays = []
    for line in sys.stdin:
        if not line.strip():
            continue
        theta, phi = (math.radians(float(x)) for x in line.split())
        d = (math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta))
        rays.append("%.12g %.12g %.12g %.12g %.12g %.12g" % (5 * d[0], 5 * d[1], 5 * d[2], -d[0], -d[1], -d[2]))
    env = dict(os.environ, RAYPATH=os.pathsep.join([".", os.path.dirname(path), libdir]))
    with tempfile.TemporaryDirectory() as tmp:
        scene = os.path.join(tmp, "scene.rad")
        with open(scene, "w") as f:
            f.write(THROUGH_SCENE.format(file=path))
        octree = os.path.join(tmp, "scene.oct")
        with open(octree, "wb") as f:
            subprocess.run([os.path.join(bindir, "oconv"), scene], stdout=f, check=True, env=env, cwd=tmp)
        proc = subprocess.run(
            [os.path.join(bindir, "rtrace"), "-h", "-ab", "0", "-av", "0", "0", "0", "-as", "0", "-ov", octree],
            input="\n".join(rays) + "\n", capture_output=True, text=True, check=True, env=env, cwd=tmp)
    for line in proc.stdout.splitlines():
        if line.strip():
            print(repr(float(line.split()[0])))


def main():
    cmd = sys.argv[1] if len(sys.argv) > 1 else ""
    if cmd == "available":
        bindir, _ = radiance_dirs()
        sys.exit(0 if os.access(os.path.join(bindir, "checkBSDF"), os.X_OK) else 1)
    elif cmd == "checkbsdf":
        print(json.dumps(checkbsdf(sys.argv[2])))
    elif cmd == "totals":
        totals(sys.argv[2])
    elif cmd == "through":
        through(sys.argv[2])
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main()
