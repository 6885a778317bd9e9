# The depth-based yaw controller of the paper (§3.4 and supplement), evdepth.fly.controller:
#   psi_dot = goal_gain (argmin_k d_k - k_c) + avoid_gain sum_k (k_c - k) exp(-alpha / d_k) exp(-(k - k_c)^2 / (2 sigma^2))
# d_k: mean inverse depth [1/m] of vertical bin k (0 = leftmost), k_c = (n_bins - 1) / 2; psi_dot > 0 turns right.
_target_: evdepth.fly.controller.ControllerConfig
n_bins: 8            # K, vertical bins of the depth map
goal_gain: 0.2       # lambda_goal [rad/s per bin]: steer towards the freest bin
avoid_gain: 1.0      # lambda_avoid [rad/s per bin]: steer away from near bins
alpha: 0.5           # [1/m]: a bin's avoidance weight is exp(-alpha / d_k)
sigma: 12.0          # [bins]: width of the Gaussian weighting of bins by their offset from the centre
max_yaw_rate: 1.0    # |psi_dot| limit [rad/s]
