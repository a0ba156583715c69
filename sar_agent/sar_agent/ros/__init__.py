"""The parts of ``RosEnv`` (imported as ``sar_agent.ros_env``), one responsibility each.

Nothing is imported here, so that ``pairing`` (pure) loads without rclpy.
"""
