"""Records Pillow's alpha for every sprig-made TGA file (run offline; not needed by the tests).

    python3 -m venv /tmp/venv && /tmp/venv/bin/pip install Pillow
    /tmp/venv/bin/python tests/data/tga/sprig-made/pillow_alpha.py

Writes pillow-alpha.json beside this script: file name -> alpha bytes (top row first, hex; 255
everywhere where Pillow gives no alpha) and Pillow's mode.
"""
import json
import pathlib

import PIL
from PIL import Image

folder = pathlib.Path(__file__).resolve().parent
recorded = {"_pillow": PIL.__version__}
for path in sorted(folder.glob("*.tga")):
    image = Image.open(path)
    image.load()
    if image.mode == "P" and image.palette.mode == "RGBA":
        # convert() drops a P image's palette alpha; look each index up instead.
        table = image.palette.palette
        alpha = bytes(table[4 * index + 3] for index in image.tobytes())
    else:
        alpha = image.convert("RGBA").getchannel("A").tobytes()
    recorded[path.name] = {"mode": image.mode, "alpha": alpha.hex()}
(folder / "pillow-alpha.json").write_text(json.dumps(recorded, indent=1, sort_keys=True) + "\n")
