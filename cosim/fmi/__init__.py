"""The FMU access layer that co-simulation and model exchange share.

``archive`` reads an FMU file: its checks, the model description, the
variables by name, the process's pool of unpacked copies and loaded
libraries; ``instance`` calls an FMU of either FMI version: the call tables
``FMI2Calls`` and ``FMI3Calls`` (one family, in fmpy's style), instantiation,
parameters by name, the status check (``FMUError``). ``cosim.plant.FMUPlant``
(the block) and ``cosim.analysis.linear_plant.ModelExchangePlant`` (the
linearisation's instance) are built on them.
"""
