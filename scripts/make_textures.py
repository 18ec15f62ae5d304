"""Regenerate the shipped table textures (datasets/textures/) from their fixed seeds.

    .venv/bin/python scripts/make_textures.py
"""

from retinakit.sim.textures import write_texture_set

if __name__ == "__main__":
    print(f"wrote {write_texture_set()}")
