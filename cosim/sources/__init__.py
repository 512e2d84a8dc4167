"""Source blocks of the diagram: blocks with no input that the controllers or
the plant read, built from the configuration by ``cosim.scenario``.

``trajectories`` (the reference: spiral, figure eight, square, hover),
``disturbances`` (the additive disturbances on U1..U4 of the ``disturbed``
scenario), ``noise`` (measurement noise on the states the controllers see),
``payload`` (the payload the vehicle picks up and drops: the FMU's
``m_payload`` input), ``wind`` (mean wind plus Dryden turbulence: the FMU's
wind inputs). Each is in the diagram of the scenarios that have it
(``[scenarios.<name>]``).
"""
