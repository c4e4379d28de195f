# Rotating-sensor designs compared on turtlebot3_world (docs/make_study_figures.py):
# which turn alpha between the two readings leaves the robot least lost?
rigs:
  - alpha_deg: 15
  - alpha_deg: 30
  - alpha_deg: 45
  - alpha_deg: 60
  - alpha_deg: 90
  - alpha_deg: 120
  - alpha_deg: 150
  - alpha_deg: 180
