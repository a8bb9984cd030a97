"""The scenario's tables beyond the plant and the formation, one module per family: ``controller``
(``[controller]`` and the plug-in kinds), ``disturbance`` (``[[disturbance]]``), ``sensing`` (``[sensors]``,
``[network]``), ``randomize`` (``[randomize]``, the environments' domain randomisation)."""
