"""The real HFO server (RoboCup half-field offense): start it, play a policy in it, read what it says.

``server`` starts ``bin/HFO`` and reads its statistics; ``agent`` is one offense agent process
that plays a policy through HFO's Python client (the feature and action mapping is
:mod:`dcdac_jax.adapters.hfo`); ``play`` runs a policy (or HFO's own agent2d offense) for a
number of trials and reports its goal rate, outcomes and trial lengths. HFO itself is not a
dependency: a built HFO tree is found at run time.
"""
