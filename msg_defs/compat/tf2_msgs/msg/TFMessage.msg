# A batch of transforms, as sent on /tf and /tf_static (ros2/geometry2: the same field and type).

# Each transform takes points from its child_frame_id into its header.frame_id.
geometry_msgs/TransformStamped[] transforms
