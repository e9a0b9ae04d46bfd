"""mjx_regrasp: batched MJX simulation of in-hand regrasping of unknown objects."""
