# Drive command for a car-like vehicle with Ackermann (front-wheel) steering.
# The steering angle is that of a virtual wheel at the centre of the front axle, positive to
# the left; speed, acceleration and jerk are measured at the rear axle's centre. Zero
# steering_angle_velocity, acceleration or jerk ask for the change as fast as possible.
float32 steering_angle          # [rad]
float32 steering_angle_velocity # [rad/s]
float32 speed                   # [m/s], negative: reverse
float32 acceleration            # [m/s^2]
float32 jerk                    # [m/s^3]
