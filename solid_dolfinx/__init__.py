"""DOLFINx explicit elastodynamics solid: lumped mass, central differences, wetted surface.

Importing this package imports DOLFINx (through ``dolfinx_solver``, which orders MPI first).
A scene without an elastic solid must not import it.
"""

from .elements import FORMULATIONS, dilatational_wave_speed, elasticity_matrix
from .meshes import (
    COLUMN_SECTIONS,
    COLUMN_TAGS,
    MeshError,
    TaggedMesh,
    box_mesh,
    column_mesh,
    plate_mesh,
    read_mesh,
)
from .solid import ElasticSolid, SolidParameterError, validate_material

__all__ = [
    "COLUMN_SECTIONS",
    "COLUMN_TAGS",
    "FORMULATIONS",
    "ElasticSolid",
    "MeshError",
    "SolidParameterError",
    "TaggedMesh",
    "box_mesh",
    "column_mesh",
    "dilatational_wave_speed",
    "elasticity_matrix",
    "plate_mesh",
    "read_mesh",
    "validate_material",
]
