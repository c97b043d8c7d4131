"""wither-jax: a differentiable simulator of fruit withering, in JAX.

Five lines from mesh to curve::

    import wither_jax as wj
    model, fruit = wj.load_default_apple()
    params = wj.make_params(model, fruit)                 # physical mode, 20 C, 60 % RH
    state, curve = wj.rollout(model, params, wj.init_state(model, params), n_steps=720, save_every=24)
    curve.observables.volume_m3                           # one value a day for 30 days
"""

from ._errors import WitherInputError as WitherInputError
from ._atomic import atomic_write as atomic_write
from ._bounds import FRUIT_SIZE_M as FRUIT_SIZE_M, MAX_STEPS as MAX_STEPS, check_fruit_size as check_fruit_size, check_memory as check_memory, steps_to_reach as steps_to_reach
from ._fruits import Fruit as Fruit, builtin_fruits as builtin_fruits, load_fruit as load_fruit
from ._run_files import atomic_output_dir as atomic_output_dir, check_output_dir as check_output_dir, package_versions as package_versions, write_run as write_run
from ._loading import FruitFiles as FruitFiles, default_apple_path as default_apple_path, fruit_files as fruit_files, fruit_model as fruit_model
from ._loading import load_default_apple as load_default_apple, load_model as load_model
from ._geometry import face_areas as face_areas, tet_volumes as tet_volumes
from ._observables import Observables as Observables, observe as observe
from ._params import SECONDS_PER_DAY as SECONDS_PER_DAY
from ._params import CONTRACTIONS as CONTRACTIONS, MODES as MODES, Params as Params, make_params as make_params
from ._parameter_table import SKIN_PARAMETERS as SKIN_PARAMETERS
from ._parameter_table import PARAMETERS as PARAMETERS, Parameter as Parameter, ParameterError as ParameterError, check_parameters as check_parameters
from ._polar import polar_rotation as polar_rotation
from ._rollout import Curve as Curve, rollout as rollout, simulate as simulate
from ._state import State as State, init_state as init_state
from ._tetgen import write_tetgen as write_tetgen
from ._step import step as step
from ._topology import CORE as CORE, FLESH as FLESH, Model as Model
from ._transpiration import saturation_vapour_pressure as saturation_vapour_pressure, transpiration_rate as transpiration_rate

__version__ = "0.1.0"
