"""The skin as a thin elastic shell on the shrinking flesh: wrinkles and folds from mechanics.

A StVK membrane with hinge bending (thickness h, E_s, ν_s) on a Pasternak
foundation that stands for the flesh (E_f, ν_f, softening with turgor), kept
from passing through itself by an IPC barrier, relaxed by Newton's method on
the sparse Hessian at every saved row of a run; checked against film-on-substrate buckling theory
(`BucklingTheory`, tests/test_shell_flat.py, tests/test_shell_sphere.py)::

    from wither_jax.shell import ShellSettings, relax_run
    settings = ShellSettings.from_fruit(wj.load_fruit("grape"))
    shell = relax_run(model.rest_nodes, model.tets, curve.positions, surface_vertices, surface_faces, settings)
"""

from ._energy import Foundation as Foundation, ShellMaterial as ShellMaterial, ShellRest as ShellRest
from ._energy import make_foundation as make_foundation, shell_energy as shell_energy
from ._flat import discrete_onset as discrete_onset, flat_strip as flat_strip
from ._mesh import ShellMesh as ShellMesh, hinge_table as hinge_table, periodic_patch as periodic_patch
from ._newton import NewtonInfo as NewtonInfo, NewtonSolver as NewtonSolver, newton_relax as newton_relax
from ._contact import SkinContact as SkinContact
from ._energy import bed_stiffness as bed_stiffness
from ._relax import RelaxInfo as RelaxInfo, relax as relax, relax_until_stationary as relax_until_stationary
from ._settings import MAX_FACES as MAX_FACES, MIN_FACES as MIN_FACES, ShellSettings as ShellSettings, check_max_faces as check_max_faces
from ._skin_shell import ShellRun as ShellRun
from ._skin_shell import estimated_faces as estimated_faces, refine_skin_mesh as refine_skin_mesh, relax_run as relax_run
from .._buckling import BucklingTheory as BucklingTheory, plane_strain_modulus as plane_strain_modulus
