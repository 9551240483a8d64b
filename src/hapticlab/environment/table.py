"""The environment table's layout: one float64 row per object, named offsets.

Every row is :data:`ENV_COLUMNS` wide. Columns 0-4 mean the same for every
kind, so that the live loop can record and ramp any row alike:

======  ==================================================================
column  meaning
======  ==================================================================
0       kind code (:data:`WALL` ... :data:`BUTTON`)
1       ``POSITION``: the object's reference position (m): a wall's or
        button's surface, a spring's or virtual mass's anchor, a region's
        lower edge
2       ``AUX``: a wall's or button's side (+1/-1), a region's upper edge (m)
3       ``STIFFNESS``: the object's stiffness field (N/m), 0 where it has none
4       ``DAMPING``: its damping field (N*s/m), 0 where it has none
5-15    kind-specific, below
======  ==================================================================

Kind-specific columns (SI units):

* wall (1): none.
* spring (2): none (``F = -k (x - x0) - b v``).
* viscous (3): none (region ``[POSITION, AUX]``, ``F = -b v`` inside).
* detents (4): 5 spacing (m), 6 peak force (N); notches at
  ``POSITION + n spacing``, active over ``[POSITION - spacing/2, AUX]``.
* texture (5): 5 wavelength (m), 6 force amplitude (N); region
  ``[POSITION, AUX]``.
* friction patch (6): 3 Dahl rest stiffness sigma (N/m), 5 Coulomb level
  (N), 6 model (1 Karnopp, 2 Dahl), 7 Karnopp stick band (m/s); region
  ``[POSITION, AUX]``.
* virtual mass (7): 3 coupling stiffness k_c (N/m), 4 coupling damping b_c
  (N*s/m), 5 mass (kg), 6 its spring k_m (N/m), 7 its damper b_m (N*s/m),
  8-11 the ZOH transition matrix ``Phi`` (row-major), 12-15 the input matrix
  ``Gamma`` (row-major, inputs ``x - x0`` and ``v``); 8-15 depend on the period.
* button (8): 3 bottom stiffness (N/m), 5 peak depth (m), 6 peak force (N),
  7 snap depth (m), 8 snap force (N), 9 bottom depth (m).

An unbounded region edge is stored as ``-+UNBOUNDED`` (1e300 m), not as an
infinity, so that a live ramp between two tables (``a + s (b - a)``) stays
finite.

Dynamic objects keep their state outside the table, :data:`ENV_STATE_PER_ROW`
slots per row, in the controller's state array (after the law's own):

* friction patch, Dahl: ``[F, x_prev, started]`` (the friction force, N; the
  previous position clamped to the patch, m, so that an entry counts from the
  edge crossed; 1 once started);
* virtual mass: ``[x_m - x0, v_m, unused]`` (m, m/s): its offset from its
  anchor and its velocity.

The initial state is all zeros (masses at rest at their anchors, Dahl patches
relaxed), so a state padded or reset with zeros is a valid initial one.
"""

from __future__ import annotations

WALL = 1.0
SPRING = 2.0
VISCOUS = 3.0
DETENTS = 4.0
TEXTURE = 5.0
FRICTION = 6.0
VIRTUAL_MASS = 7.0
BUTTON = 8.0

ENV_COLUMNS = 16
#: state slots per row in the controller's state array
ENV_STATE_PER_ROW = 3

KIND, POSITION, AUX, STIFFNESS, DAMPING = range(5)
# detents and texture
PITCH, AMPLITUDE = 5, 6
# friction patch
COULOMB, MODEL, STICK_BAND = 5, 6, 7
KARNOPP, DAHL = 1.0, 2.0
# virtual mass
MASS, MASS_STIFFNESS, MASS_DAMPING, PHI, GAMMA = 5, 6, 7, 8, 12
# button
PEAK_DEPTH, PEAK_FORCE, SNAP_DEPTH, SNAP_FORCE, BOTTOM_DEPTH = 5, 6, 7, 8, 9

UNBOUNDED = 1.0e300
