"""What every dualarm node shares: names, parameter schemas and loader, QoS, message conversions.

The modules ``names``, ``params`` and ``robot`` import without rclpy; ``qos`` and ``conversions``
need it.
"""
