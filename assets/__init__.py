"""The generated meshes, shipped in the wheel as package data (`antleg urdf` writes them)."""
