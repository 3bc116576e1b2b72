"""The generated URDF, shipped in the wheel as package data (`antleg urdf` writes it)."""
