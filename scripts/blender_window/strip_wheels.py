"""Copy an extension zip without its bundled wheels (run.sh --strip-wheels).

For a Blender on Python 3.14 (Debian sid), which refuses a zip whose wheels are cp311/cp313
only: the copy drops ``wheels/`` and the manifest's ``wheels = [...]`` list, so the rest of the
workflow can be driven there. Usage: strip_wheels.py SRC.zip DST.zip
"""
import re
import sys
import zipfile


def main(src: str, dst: str) -> None:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename.startswith("wheels/"):
                continue
            data = zin.read(item.filename)
            if item.filename == "blender_manifest.toml":
                data = re.sub(rb"(?ms)^wheels\s*=\s*\[.*?^\]\s*$", b"", data)
            zout.writestr(item, data)


if __name__ == "__main__":
    main(*sys.argv[1:3])
