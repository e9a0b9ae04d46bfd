"""The simulated world, the experimenter's side: the hand and the object, the initial grasp,
the sensors' error model, an episode's sensing, scoring and logging, and pictures.

    objects, grasp_synthesis, hand_model   the object set; the initial grasp; the hand's MJCF
    scene                                  MjSpec edits, the MJX model, reset, weld, substeps
    sensors                                physics state -> Observation, with noise from a key
    params                                 the episode's traced numbers (controller's + noise)
    episode                                sensors -> controller -> physics, one cycle at a time
    randomize                              per-episode friction, mass and size
    rollout, render                        the grasp-and-hold job; headless pictures and replays
"""
