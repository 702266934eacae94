# Planar trefoil knot, eq. (6.1): r(t) = a [sin wt + 2 sin 2wt, cos wt - 2 cos 2wt] + centre.
name: trefoil
a: 0.14             # amplitude [m]
omega: 0.1          # angular frequency w [rad/s]
centre: [0.9, 1.1]  # shift x_bar [m]
