"""The paper's 23-DOF model: what a change to the physics touches.

The derivation (`derive`, sympy's Kane's method) writes the generated C under `_generated/`;
`layout` describes once the structs Python and C share; `native/` is the hand-written runtime
(terrain, contact and friction, forces, integrators, motors) compiled with it; `runtime` loads and
binds it; `integrators` is the one table of integration methods; `extensions` adds forces the
paper's model leaves out. Nothing here knows about studies, the bus or ROS.
"""
