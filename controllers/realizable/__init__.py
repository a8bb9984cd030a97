"""The realizable variant of the paper's controller (``controller.variant = "realizable"``, issue 34).

The published design (TGESO + TBLF backstepping + AETM, ``quavmj.controllers.formation``) with what a
real airframe needs added around its stages, one module per mechanism (controllers/README.md §16):

* ``allocation``  the airframe's feasible wrench set (the mixer's, as plain numbers) and the
  projection of a command onto it, thrust before roll/pitch before yaw;
* ``antiwindup``  the auxiliary system fed by the part of the command the projection removed
  (Chen, Ge & Ren 2011; Wen, Zhou, Ding & Wang 2011);
* ``command_filter``  the first-order actuator lag inverted through a command filter
  (command-filtered backstepping, Farrell, Polycarpou, Sharma & Dong 2009);
* ``predictor``  the state over the known command-link delay, from the commands in flight;
* ``records``  the validated parameters and the preallocated state of the above;
* ``step``  the composed compiled kernel.
"""
