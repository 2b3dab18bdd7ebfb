"""The robot and its formulas: the parameters (Table 1), the URDF and MJCF generated from them, the Pinocchio
models built from those, and a plant's perturbed parameters (model error).

No re-exports: import the module you need (``from t2biped.robot.params import BipedParams``), so that
importing one of them never loads the others.
"""
