"""PNG plots of an analysis (matplotlib, Agg backend: no display needed)."""

import os

import numpy as np


def write_plots(report, directory):
    """Write loci.png, kinematics.png, torque.png and joint_forces.png into ``directory``.

    Returns the list of written paths.
    """
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot

    os.makedirs(directory, exist_ok=True)
    arrays = report['arrays']
    cycle, breakdown, forces = arrays['cycle'], arrays['breakdown'], arrays['forces']
    crank_deg = np.degrees(arrays['q'] - arrays['q'][0])
    written = []

    def save(figure, name):
        path = os.path.join(directory, name)
        figure.tight_layout()
        figure.savefig(path, dpi=110)
        pyplot.close(figure)
        written.append(path)

    figure, axes = pyplot.subplots(figsize=(6, 6))
    for name, style in (('B', ':'), ('C', '-'), ('E', '-')):
        points = cycle[name]
        axes.plot(points.real, points.imag, style, label=f'locus of {name}')
    pose = [0.0, cycle['B'][0], cycle['C'][0]]  # the linkage at the first sample
    axes.plot([p.real for p in pose], [p.imag for p in pose], 'k-o', lw=2, label='crank, coupler')
    d_point = arrays['d_point']
    axes.plot([d_point.real, cycle['E'][0].real], [d_point.imag, cycle['E'][0].imag], 'b-o',
              lw=2, label='rocker + board (D..E)')
    axes.set_aspect('equal')
    axes.set_xlabel('x (m), frame at A')
    axes.set_ylabel('y (m)')
    axes.legend(loc='best', fontsize=8)
    axes.set_title(f'swing {report["rocker_swing_deg"]:.1f} deg')
    save(figure, 'loci.png')

    figure, (angle_axes, rate_axes) = pyplot.subplots(2, 1, figsize=(7, 6), sharex=True)
    angle_axes.plot(crank_deg, np.degrees(cycle['rocker_angle']), label='rocker')
    angle_axes.plot(crank_deg, np.degrees(cycle['coupler_angle']), label='coupler')
    angle_axes.plot(crank_deg, np.degrees(cycle['transmission_angle']), label='transmission')
    angle_axes.set_ylabel('angle (deg)')
    angle_axes.legend(fontsize=8)
    qd, qdd = arrays['qd'], arrays['qdd']
    rate_axes.plot(crank_deg, cycle['v1'] * qd, label='rocker rate (rad/s)')
    rate_axes.plot(crank_deg, cycle['v2'] * qd * qd + cycle['v1'] * qdd,
                   label='rocker acceleration (rad/s^2)')
    rate_axes.set_xlabel('crank angle from start (deg)')
    rate_axes.legend(fontsize=8)
    save(figure, 'kinematics.png')

    figure, axes = pyplot.subplots(figsize=(7, 4))
    for part in ('inertial', 'gravity', 'damping', 'spring', 'friction', 'coulomb', 'total'):
        axes.plot(crank_deg, getattr(breakdown, part), label=part,
                  lw=2 if part == 'total' else 1)
    axes.set_xlabel('crank angle from start (deg)')
    axes.set_ylabel('crank torque (N m)')
    axes.legend(fontsize=8, ncol=2)
    save(figure, 'torque.png')

    figure, axes = pyplot.subplots(figsize=(7, 4))
    for joint in 'ABCD':
        axes.plot(crank_deg, np.abs(getattr(forces, joint)), label=f'|F_{joint}|')
    axes.set_xlabel('crank angle from start (deg)')
    axes.set_ylabel('joint force (N)')
    axes.legend(fontsize=8)
    save(figure, 'joint_forces.png')
    return written
