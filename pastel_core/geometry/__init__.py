"""Geometry: conventions, rigid and similarity transforms, pinhole cameras and
the converters from foreign camera formats. All functions work on torch tensors
and accept leading batch dimensions."""
