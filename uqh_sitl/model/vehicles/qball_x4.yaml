# Quanser Qball-X4, the testbed of Liu et al. (ICUAS'17). Symbols of the paper's Eq. 1-3.
# Sources and decisions: docs/paper.md §1.
name: qball-x4
m_kg: 1.4            # mass [source: Quanser Qball-X4 simulator slides]
g_mps2: 9.81
L_m: 0.2             # arm length [decision]
Ix_kgm2: 0.03        # [decision]
Iy_kgm2: 0.03        # [decision]
Iz_kgm2: 0.04        # [decision]
K1: 0.01             # translational drag, N s/m [decision]
K2: 0.01
K3: 0.01
K4: 0.012            # rotational drag, N m s/rad [decision]
K5: 0.012
K6: 0.012
Cm_m: 0.033          # yaw moment per newton of thrust, = 4/120 [decision]
Km_N: 120.0          # rotor thrust per unit PWM command [source]
wm_radps: 15.0       # rotor bandwidth omega_m [source]
uc_max: 0.05         # PWM command saturation, 6 N per rotor [decision]
# Battery and power (docs/paper.md §7)
batt_cells: 3              # 3S LiPo [decision]
batt_capacity_mah: 5000    # [decision] the Qball-X4 flies two 3S 2500 mAh packs, modelled as one; = BATT_CAPACITY
batt_r_cell_ohm: 0.010     # internal resistance per cell, 30 mOhm per pack [decision]
rotor_radius_m: 0.127      # 10-inch propellers [decision]
rotor_fm: 0.6              # rotor figure of merit [decision]
motor_eff: 0.75            # motor and ESC efficiency [decision]
avionics_w: 5.0            # computer, radio, sensors [decision]
air_density_kgpm3: 1.225   # ISA sea level
# Horizontal scanning rangefinder (issue 16): simulated when the scenario holds an
# obstacle with known: false; sent as OBSTACLE_DISTANCE (72 sectors, body frame) [decision]
prx_range_m: 30.0          # range; beyond it a sector reads "no obstacle"
prx_rate_hz: 10.0          # scans per second of sim time
prx_sectors: 72
prx_increment_deg: 5.0
prx_min_m: 0.2
prx_noise_m: 0.05          # 1-sigma range noise, seeded
prx_dropout: 0.01          # probability that a sector has no reading, seeded
prx_subrays: 5             # rays cast per sector; the sector reports the nearest
