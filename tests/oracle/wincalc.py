#!/usr/bin/env python3
"""WINDOW's calculation engine as an oracle for gonio's tests, through the `pywincalc` wheel.

  wincalc.py available              exit 0 when the wheel can be used
  wincalc.py totals FILE            load FILE as a shading layer of a one-layer system on the
                                    Klems Full basis, as WINDOW does; print as JSON, for the
                                    PHOTOPIC and SOLAR methods, the front and back
                                    direct-hemispherical T and R at normal incidence

The engine ends with a segmentation fault on some incomplete files (pywincalc 3.3.1); the
caller runs each file in its own process, so that shows as a failed exit status.

Install the wheel with scripts/install-oracles.sh.
"""
import json
import os
import sys


def totals(path):
    import pywincalc

    layer = pywincalc.parse_bsdf_xml_file(os.path.abspath(path))
    system = pywincalc.GlazingSystem(
        solid_layers=[layer],
        gap_layers=[],
        bsdf_hemisphere=pywincalc.BSDFHemisphere.create(pywincalc.BSDFBasisType.FULL),
    )
    out = {}
    for method in ["PHOTOPIC", "SOLAR"]:
        r = system.optical_method_results(method).system_results
        out[method] = {
            side: {
                "T": getattr(r, side).transmittance.direct_hemispherical,
                "R": getattr(r, side).reflectance.direct_hemispherical,
            }
            for side in ["front", "back"]
        }
    return out


def main():
    cmd = sys.argv[1] if len(sys.argv) > 1 else ""
    if cmd == "available":
        import pywincalc  # noqa: F401

        return 0
    if cmd == "totals" and len(sys.argv) == 3:
        print(json.dumps(totals(sys.argv[2])))
        return 0
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
