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
  created: '2026-12-16T18:07:14Z'
joints:
  elbow:
    linear:
      structure: [2, 1, 1]
      a: [-1.4402837689128674, 0.4401017626652715]
      b: [0.020506004794478536]
      rt2: 0.999844
      yic: -20.9402
      aic: -3.1819
      a_se: [0.0013284945128345608, 0.0013271337184190288]
      b_se: [4.814200385734095e-05]
      sigma2: 0.04137876524833334
      n_samples: 1957
      method: sriv
      y0: [-61.865234]
      u0: [0.708022]
      u_g:
      - fn: cos
        angle: elbow
        coeff: 12.985395765773957
        se: 0.11714586702381426
      - fn: sin
        angle: elbow
        coeff: 0.6629565951960865
        se: 0.033358427904831574
      - fn: cos
        angle: wrist
        coeff: -0.296460326552121
        se: 0.1353450804406277
      - fn: sin
        angle: wrist
        coeff: 0.22536497637645328
        se: 0.10176578779007545
      checks:
        max_pole: 1.000325
        step_speed: 0.920812
        eq19_speed: 0.91617
        speed_ratio: 1.005067
  shoulder:
    linear:
      structure: [2, 2, 3]
      a: [-1.307466741297099, 0.31221227956704084]
      b: [0.012450673922921755, 0.00769111210468279]
      rt2: 0.999857
      yic: -16.0995
      aic: -3.2453
      a_se: [0.007266377930933532, 0.007317476670319037]
      b_se: [0.00016198022124001802, 0.0003523009817393843]
      sigma2: 0.038799628328308015
      n_samples: 1955
      method: sriv
      y0: [14.611816]
      u0: [-4.397881]
      u_g:
      - fn: cos
        angle: shoulder
        coeff: 29.437970384047023
        se: 1.3750799505361708
      - fn: sin
        angle: shoulder
        coeff: -11.690560463570304
        se: 1.749052322839056
      - fn: cos
        angle: elbow
        coeff: 0.08678965284988971
        se: 0.2518903865029713
      - fn: sin
        angle: elbow
        coeff: -0.23194818387571667
        se: 0.06805268764313695
      - fn: cos
        angle: wrist
        coeff: -0.2854329077133499
        se: 0.25646200434934335
      - fn: sin
        angle: wrist
        coeff: 0.4645925545019121
        se: 0.207132984609832
      checks:
        max_pole: 0.993078
        step_speed: 0.647647
        eq19_speed: 0.746907
        speed_ratio: 0.867105
  slew:
    linear:
      structure: [3, 2, 1]
      a: [-2.149798691947894, 1.4418908415583627, -0.2920751837150551]
      b: [0.0014624724767530982, 0.00559013527438079]
      rt2: 0.99959
      yic: -14.6175
      aic: -2.8712
      a_se: [0.009020391450318079, 0.016314329986472195, 0.007297807030002943]
      b_se: [8.963648143631935e-05, 0.00017120705576138004]
      sigma2: 0.05633940082457914
      n_samples: 1956
      method: sriv
      y0: [-19.311523]
      u0: [0.024104]
      checks:
        max_pole: 0.999881
        step_speed: 1.221918
        eq19_speed: 1.283485
        speed_ratio: 0.952032
  wrist:
    linear:
      structure: [2, 1, 2]
      a: [-1.389397032354101, 0.38914379141787303]
      b: [0.06904838891871046]
      rt2: 0.998268
      yic: -17.2084
      aic: -0.9113
      a_se: [0.0024525472611656484, 0.0024505556833804305]
      b_se: [0.000271264187120162]
      sigma2: 0.40077995477755574
      n_samples: 1957
      method: sriv
      y0: [-80.322266]
      u0: [0.376483]
      u_g:
      - fn: cos
        angle: wrist
        coeff: 7.893106487283143
        se: 0.0545938572576659
      - fn: sin
        angle: wrist
        coeff: 0.5114551360735161
        se: 0.038749901803858254
      checks:
        max_pole: 1.000414
        step_speed: 2.846722
        eq19_speed: 2.998796
        speed_ratio: 0.949288
