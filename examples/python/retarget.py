#!/usr/bin/env python3
"""Retargets a shared clip onto a shared character through a rigless server (docs/python.md):
    /usr/bin/python3 examples/python/retarget.py [--server HOST:PORT] [--out knight.glb]
Without --server it starts a local one (`rigless serve`, the shipped model)."""
import argparse, os
from pathlib import Path

import rigless

parser = argparse.ArgumentParser(description=__doc__)
parser.add_argument("--server"), parser.add_argument("--out", default="knight_epileptic.glb")
args = parser.parse_args()
shared = Path(os.environ.get("RIGLESS_SHARED", Path(__file__).parents[2] / "../shared")) / "assets"

source = rigless.load_motion(shared / "assimp-rigged-misc/BCN_Epileptic.glb", "Epileptisch", frames=30)
target = rigless.load_character(shared / "kaykit-adventurers/Knight.glb")
server = None if args.server else rigless.LocalServer()
client = rigless.Client(args.server or server.address)
frames = client.retarget(source, source.frames, target, progress=lambda done, total: print(f"\r{done}/{total}", end=""))
skin = rigless.fit_skin(target, client.skinning(target), frames, part_names=client.model_info().part_names, fps=source.fps)
rigless.write_skinned(target, skin, args.out)  # the Knight's own file, a skin of one joint per part
print(f"\n{source.description} -> {target.name}: {len(frames)} frames, skin within {skin.max_error:.1e} of the height; wrote {args.out}")
if server:
    server.stop()
