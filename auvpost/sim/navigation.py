"""The vehicle's navigation as a real AUV logs it: INS/DVL dead reckoning with drift, sparse noisy USBL fixes,
a depth sensor, and the Kalman-filtered estimate with its covariance."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from auvpost.geometry import matrix_to_quat, quat_to_matrix
from auvpost.io.nav import NavTrack
from auvpost.sim.config import NavConfig
from auvpost.sim.mission import Trajectory, _rpy_matrix

WATER_DENSITY = 1025.0  # kg/m³
GRAVITY = 9.81
ATMOSPHERE = 101325.0  # Pa


@dataclass
class NavLog:
    """Everything the navigation stack logs, at its own times."""

    t: np.ndarray  # filtered estimate and dead reckoning
    position: np.ndarray
    orientation: np.ndarray
    covariance: np.ndarray  # (K, 6, 6)
    dr_position: np.ndarray
    usbl_t: np.ndarray
    usbl_xy: np.ndarray
    depth_t: np.ndarray
    depth: np.ndarray  # m, positive down
    imu_t: np.ndarray
    imu_orientation: np.ndarray
    imu_rate: np.ndarray
    imu_accel: np.ndarray


def truth_track(traj: Trajectory) -> NavTrack:
    """The true trajectory as an interpolable track."""
    return NavTrack(traj.times, traj.positions, traj.orientations, np.full((len(traj.times), 6, 6), np.nan), max_gap=1.0)


def _rpy(quat: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    m = quat_to_matrix(quat)
    yaw = np.arctan2(m[:, 1, 0], m[:, 0, 0])
    pitch = -np.arcsin(np.clip(m[:, 2, 0], -1, 1))
    roll = np.arctan2(m[:, 2, 1], m[:, 2, 2])
    return roll, pitch, yaw


def simulate_navigation(traj: Trajectory, cfg: NavConfig, seed: int) -> NavLog:
    rng = np.random.default_rng(seed + 3000)
    truth = truth_track(traj)
    dt = 1.0 / cfg.rate
    t = np.arange(traj.times[0], traj.times[-1], dt)
    pos, quat, _ = truth.interpolate(t)
    roll, pitch, yaw = _rpy(quat)
    # heading: slow random-walk drift plus white noise; roll / pitch from the INS are nearly exact
    drift = np.cumsum(rng.normal(0, np.deg2rad(cfg.heading_drift_deg) * np.sqrt(dt), len(t)))
    yaw_m = yaw + drift + rng.normal(0, np.deg2rad(cfg.heading_noise_deg), len(t))
    roll_m = roll + rng.normal(0, np.deg2rad(0.05), len(t))
    pitch_m = pitch + rng.normal(0, np.deg2rad(0.05), len(t))
    rot_true = quat_to_matrix(quat)
    rot_meas = _rpy_matrix(roll_m, pitch_m, yaw_m)
    v_world = np.gradient(pos, dt, axis=0)
    v_body = np.einsum("nji,nj->ni", rot_true, v_world)
    bias = rng.normal(0, cfg.dvl_bias, 3)
    v_dvl = v_body + bias + rng.normal(0, cfg.dvl_noise, v_body.shape)
    step = np.einsum("nij,nj->ni", rot_meas, v_dvl) * dt
    dr = pos[0] + np.vstack([np.zeros(3), np.cumsum(step[:-1], axis=0)])
    # depth sensor
    depth_t = np.arange(traj.times[0], traj.times[-1], 1.0 / cfg.depth_rate)
    depth_true = -truth.interpolate(depth_t)[0][:, 2]
    depth = depth_true + rng.normal(0, cfg.depth_noise, len(depth_t))
    # USBL fixes
    usbl_t = np.arange(traj.times[0] + cfg.usbl_interval, traj.times[-1], cfg.usbl_interval)
    usbl_xy = truth.interpolate(usbl_t)[0][:, :2] + rng.normal(0, cfg.usbl_noise, (len(usbl_t), 2))
    # Kalman filter on the horizontal position: dead-reckoning increments predict, USBL fixes correct
    q = (cfg.dvl_bias ** 2 + cfg.dvl_noise ** 2 * dt + (np.deg2rad(cfg.heading_drift_deg) * 1.5) ** 2) * dt * 4.0
    x = pos[0, :2] + rng.normal(0, cfg.usbl_noise, 2)
    p = np.eye(2) * cfg.usbl_noise ** 2
    r = np.eye(2) * cfg.usbl_noise ** 2
    est = np.empty((len(t), 2))
    cov_xy = np.empty((len(t), 2, 2))
    fix = 0
    for k in range(len(t)):
        if k:
            x = x + step[k - 1, :2]
            p = p + np.eye(2) * q
        while fix < len(usbl_t) and usbl_t[fix] <= t[k]:
            gain = p @ np.linalg.inv(p + r)
            x = x + gain @ (usbl_xy[fix] - x)
            p = (np.eye(2) - gain) @ p
            fix += 1
        est[k], cov_xy[k] = x, p
    # depth: complementary filter, DVL vertical motion between depth samples, each sample pulling by gain α
    alpha = 0.1
    z_meas = -np.interp(t, depth_t, depth)
    z_est = np.empty(len(t))
    z_est[0] = z_meas[0]
    for k in range(1, len(t)):
        pred = z_est[k - 1] + step[k - 1, 2]
        z_est[k] = pred + alpha * (z_meas[k] - pred)
    depth_var = cfg.depth_noise ** 2 * alpha / (2 - alpha) + (cfg.dvl_noise * dt) ** 2 / alpha
    cov = np.zeros((len(t), 6, 6))
    cov[:, :2, :2] = cov_xy
    cov[:, 2, 2] = depth_var
    cov[:, 3, 3] = cov[:, 4, 4] = np.deg2rad(0.05) ** 2
    cov[:, 5, 5] = np.deg2rad(cfg.heading_noise_deg) ** 2 + (np.deg2rad(cfg.heading_drift_deg) ** 2) * (t - t[0])
    imu_t = np.arange(traj.times[0], traj.times[-1], 1.0 / cfg.imu_rate)
    imu_pos, imu_quat, _ = truth.interpolate(imu_t)
    rate = np.gradient(np.unwrap(_rpy(imu_quat)[2])) * cfg.imu_rate
    accel = np.gradient(np.gradient(imu_pos, axis=0), axis=0) * cfg.imu_rate ** 2 + np.array([0, 0, GRAVITY])
    imu_rot = quat_to_matrix(imu_quat)
    return NavLog(
        t=t, position=np.column_stack([est, z_est]), orientation=matrix_to_quat(rot_meas), covariance=cov,
        dr_position=np.column_stack([dr[:, :2], z_est]), usbl_t=usbl_t, usbl_xy=usbl_xy, depth_t=depth_t, depth=depth,
        imu_t=imu_t, imu_orientation=imu_quat, imu_rate=np.column_stack([np.zeros((len(imu_t), 2)), rate]),
        imu_accel=np.einsum("nji,nj->ni", imu_rot, accel),
    )


def depth_to_pressure(depth: np.ndarray) -> np.ndarray:
    return ATMOSPHERE + WATER_DENSITY * GRAVITY * np.asarray(depth)
