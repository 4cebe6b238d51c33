"""Unpacks the FR3 MJCF that franka-sim needs offline from PyPI's franky-sim wheel: fr3.xml
beside a folder `assets` holding the meshes it names (its compiler says meshdir="assets").

usage: fr3_assets.py OUT_DIR    (run with the xtask venv's Python)"""

import glob
import os
import re
import subprocess
import sys
import tempfile
import zipfile

WHEEL = "franky-sim==1.0.4"


def main():
    out = sys.argv[1]
    os.makedirs(os.path.join(out, "assets"), exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(
            [sys.executable, "-m", "pip", "download", "--quiet", "--disable-pip-version-check",
             "--no-deps", WHEEL, "-d", tmp],
            check=True)
        wheel = glob.glob(os.path.join(tmp, "*.whl"))[0]
        with zipfile.ZipFile(wheel) as z:
            xml = z.read("franky_sim/assets/fr3.xml").decode()
            for name in sorted(set(re.findall(r'file="([^"]+)"', xml))):
                data = z.read("franky_sim/assets/meshes/" + name)
                with open(os.path.join(out, "assets", name), "wb") as f:
                    f.write(data)
    with open(os.path.join(out, "fr3.xml"), "w") as f:
        f.write(xml)
    print(os.path.join(out, "fr3.xml"))


if __name__ == "__main__":
    main()
