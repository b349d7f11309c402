"""
gantry-identify's library: the identification trials offline, and their outputs.

:mod:`.run` runs one trial per axis with the multisine as the feedforward of the running
feedback (learning off); :mod:`.outputs` writes frf.npz, frf.csv and the Bode plot. The
estimation itself is :mod:`ilc_core.identify`, free of ROS, for the learning designs too.
"""
