"""Numpy motion math (no torch): the feature layout, the HumanML3D codec, skeletons, joint maps, retiming."""
