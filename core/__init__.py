"""ActFormer Lab model core: skeletons, representations, latent prior, models, data, training.

Pure torch + numpy. Nothing here imports Qt or VTK (checked by an import-linter contract).
"""
