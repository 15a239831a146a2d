"""DOLFINx explicit elastodynamics solid: lumped mass, central differences, wetted surface.

Importing this package imports DOLFINx (through ``dolfinx_solver``, which orders MPI first).
A scene without an elastic solid must not import it.
"""

from .elements import FORMULATIONS, dilatational_wave_speed, elasticity_matrix
from .meshes import MeshError, TaggedMesh, box_mesh, plate_mesh, read_mesh
from .solid import ElasticSolid, SolidParameterError, validate_material

__all__ = [
    "FORMULATIONS",
    "ElasticSolid",
    "MeshError",
    "SolidParameterError",
    "TaggedMesh",
    "box_mesh",
    "dilatational_wave_speed",
    "elasticity_matrix",
    "plate_mesh",
    "read_mesh",
    "validate_material",
]
