"""What a run is composed of: one slot per component, each a class that owns its table and brings a
compiled law to the loop.

``controllers/`` (one file per law), ``references``, ``disturbances``, ``actuators``, ``sensors``,
``plant`` (the rigid body, (1)), ``differentiator`` (the paper's (15)), ``integrators``, ``monitor``
(Theorem 1, checked in the loop); the machinery that finds a slot's classes: ``_component`` (the
built-ins by their ``TYPE``, a user's class of any slot) and ``_user`` (loading ``module:Class`` or
``file.py:Class``), and ``controller_file`` (a file's ``[controller]``).

Components depend on ``geometry`` and on the shared modules at the top of the package
(``_jit``, ``exceptions``, ``validate``, ``_files``), not on ``loop`` or ``apps``.

Nothing is imported here, so importing one component does not load the others.
"""
