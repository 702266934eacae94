# Lissajous curve, eq. (6.2): r(t) = [a cos(wt + phi), b sin(n wt)] + centre.
name: lissajous
a: 0.4              # x amplitude [m]
b: 0.2              # y amplitude [m]
omega: 1.0          # angular frequency w [rad/s]
phi: 1.5707963267948966  # phase phi [rad] (pi/2)
n: 1.5              # frequency ratio
centre: [0.9, 1.2]  # shift x_bar [m]
