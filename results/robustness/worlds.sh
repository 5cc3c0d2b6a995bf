# The robustness columns: each world option at two strengths, surveillance noise at two,
# and all together (sourced by screen2.sh and table24h.sh).
declare -A W=(
  [ideal]=""
  [latency1]="world.command_delay_steps=1"
  [latency2]="world.command_delay_steps=2"
  [noncompliant5]="world.noncompliant_fraction=0.05"
  [noncompliant10]="world.noncompliant_fraction=0.1"
  [wind10]="world.wind_east_mps=10 world.wind_gust_std_mps=2"
  [wind20]="world.wind_east_mps=20 world.wind_gust_std_mps=5"
  [response_bluesky]="world.response_accel_mps2=0.71 world.response_climb_mps=7.6 world.response_turn_dps=1.13"
  [response_double]="world.response_accel_mps2=1.42 world.response_climb_mps=15.2 world.response_turn_dps=2.26"
  [noise150]="surveillance.noise_pos_m=150 surveillance.noise_alt_m=15 surveillance.noise_vel_mps=3 surveillance.dropout=0.02"
  [noise500]="surveillance.noise_pos_m=500 surveillance.noise_alt_m=30 surveillance.noise_vel_mps=8 surveillance.dropout=0.1"
  [all]="world.command_delay_steps=1 world.noncompliant_fraction=0.05 world.wind_east_mps=10 world.wind_gust_std_mps=2 world.response_accel_mps2=0.71 world.response_climb_mps=7.6 world.response_turn_dps=1.13"
)
W[all_noise]="${W[all]} ${W[noise150]}"
COLUMNS="ideal latency1 latency2 noncompliant5 noncompliant10 wind10 wind20 response_bluesky response_double noise150 noise500 all all_noise"
