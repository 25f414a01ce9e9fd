format: armlab-dbm-models/1
form: deviation
coordinates: motor
sample_time: 0.04
units:
  y: deg
  u: normalized
provenance:
  source: CSV identification_data.csv
  tool: dbm_identify (arm_dbm_model)
  created: '2026-12-16T19:11:37Z'
joints:
  elbow:
    linear:
      structure: [2, 2, 1]
      a: [-1.2767026975052755, 0.27670269750527543]
      b: [0.016571951395684226, 0.009800202657128377]
      rt2: 0.999816
      yic: -13.2779
      aic: -4.2259
      a_se: [0.004509655188352593]
      b_se: [9.015734906632353e-05, 0.00017662391037273205]
      sigma2: 0.014562682634431362
      n_samples: 1787
      method: sriv
      y0: [-12.731934]
      u0: [0.539633]
      u_g:
      - fn: cos
        angle: elbow
        coeff: 12.22195776966407
        se: 2.862421104286518
      - fn: sin
        angle: elbow
        coeff: 0.0216352802534019
        se: 0.4722863420700617
      checks:
        max_pole: 1.0
        step_speed: 0.911525
        eq19_speed: 0.91617
        speed_ratio: 0.99493
      integrator: true
      rt2_velocity: 0.991717
  shoulder:
    linear:
      structure: [2, 2, 3]
      a: [-1.2773197675139134, 0.27731976751391346]
      b: [0.012610506918071944, 0.007556859569418038]
      rt2: 0.94124
      yic: -10.609
      aic: -3.6161
      a_se: [0.008929386532038746]
      b_se: [0.00013974656733959593, 0.0002771677838981317]
      sigma2: 0.026797071649930455
      n_samples: 1785
      method: sriv
      y0: [25.20752]
      u0: [17.986412]
      u_g:
      - fn: cos
        angle: shoulder
        coeff: 3.988949818769798
        se: 3.7396144862463148
      - fn: sin
        angle: shoulder
        coeff: -13.005065887382635
        se: 3.973338862884144
      checks:
        max_pole: 1.0
        step_speed: 0.697659
        eq19_speed: 0.746907
        speed_ratio: 0.934064
      integrator: true
      rt2_velocity: 0.970425
  slew:
    linear:
      structure: [2, 3, 1]
      a: [-1.7776930215202087, 0.7776730619038834]
      b: [0.0030309324956864212, 0.002760921412246888, 0.005329832766131821]
      rt2: 0.999851
      yic: -14.5646
      aic: -3.0542
      a_se: [0.0005465811168465995, 0.0005460836923428945]
      b_se: [0.00014581259197829233, 0.0003067824991613644, 0.00018475151596110184]
      sigma2: 0.046897152236312085
      n_samples: 1787
      method: sriv
      y0: [-50.500488]
      u0: [0.048959]
      checks:
        max_pole: 1.00009
        step_speed: 1.234801
        eq19_speed: 1.283485
        speed_ratio: 0.962069
  wrist:
    linear:
      structure: [2, 3, 1]
      a: [-1.4556908995283306, 0.4556908995283306]
      b: [0.020232009978927785, 0.038111591778317, 0.005586526195786376]
      rt2: 0.999134
      yic: -11.5578
      aic: -3.264
      a_se: [0.003967434758226344]
      b_se: [0.0002049187703885637, 0.00028886128348926555, 0.0004072131010840688]
      sigma2: 0.038063403830257796
      n_samples: 1786
      method: sriv
      y0: [-65.112305]
      u0: [0.381285]
      u_g:
      - fn: cos
        angle: wrist
        coeff: 7.547799279404402
        se: 0.773227960671161
      - fn: sin
        angle: wrist
        coeff: 0.37756252657703315
        se: 0.4169150431511057
      checks:
        max_pole: 1.0
        step_speed: 2.936283
        eq19_speed: 2.998796
        speed_ratio: 0.979154
      integrator: true
      rt2_velocity: 0.993108
