"""VOA-Grasp actor side: the actor node, its belief tracker, grasp planning and grasp execution
over the lab drivers (:mod:`voa_drivers.ur`, :mod:`voa_drivers.twofg7`).
"""

__version__ = "0.1.0"
