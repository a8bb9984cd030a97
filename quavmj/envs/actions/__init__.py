"""What a policy's action means: the action types and their hover-centred ranges (``types``), the
controller that puts the action in the control stage's place (``controller``) and the compiled inner
loops behind the ``attitude`` and ``velocity`` types (``inner_loops``)."""
