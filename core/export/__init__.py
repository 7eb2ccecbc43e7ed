"""Exporters: write a `core.motion.Motion` to formats other tools read (BVH: `core.export.bvh`)."""
