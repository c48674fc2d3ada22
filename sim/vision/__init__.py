"""Simulated stereo vision of the iCub: rendering, edges, ECVD extraction and its oracle.

Modules
-------
``render``      stereo rendering from the eye links with PyBullet's CPU renderer (RGB, depth,
                segmentation), intrinsics / extrinsics, depth linearisation, gaze fixation.
``edges``       Canny-like colour edge detection with sub-pixel positions (scipy.ndimage).
``ecvd``        ECVDs from a stereo pair: back-projection, stereo confirmation and
                triangulation, segment fitting, vision noise; the target's object model.
``oracle``      the geometric sampler of the known shapes' edges, and errors against it.
``evaluation``  extraction errors per body kind and edge type.
``observe``     one call for a clutter scene in a world: fixate, render, extract.

Frames and units: world frame of :mod:`sim.robot.world` (m, rad, z up); camera frames with
``z`` along the optical axis, ``x`` right, ``y`` down (:mod:`sim.robot.camera`); pixels from
the top-left image corner. Descriptors are :class:`models.ecvd.ECVDs` labelled by body
(:mod:`sim.robot.clutter_scene`: target 0, clutter >= 1).
"""
