"""The plant: the MuJoCo scene, state read-out, actuation (site motors or the wrench callback),
disturbances and wind, the leader's trajectory, and the paper's reference model of eq. (1).
Never imports ``quavmj.controllers``."""
