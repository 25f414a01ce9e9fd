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
  created: '2026-12-16T18:57:18Z'
joints:
  elbow:
    linear:
      structure: [2, 2, 1]
      a: [-1.1796427345657738, 0.17964273456577384]
      b: [0.008126766153003609, 0.019601877026099026]
      rt2: 0.999306
      yic: -10.0028
      aic: -2.5117
      a_se: [0.008005139322441106]
      b_se: [0.00020015505482690334, 0.0002964540169721346]
      sigma2: 0.08086036018797155
      n_samples: 1787
      method: sriv
      y0: [-14.611816]
      u0: [1.46655]
      u_g:
      - fn: cos
        angle: elbow
        coeff: 13.182979458583024
        se: 5.975773431177257
      - fn: sin
        angle: elbow
        coeff: -0.163361024875217
        se: 1.1478642469600762
      checks:
        max_pole: 1.0
        step_speed: 0.845017
        eq19_speed: 0.91617
        speed_ratio: 0.922337
  shoulder:
    linear:
      structure: [2, 2, 3]
      a: [-1.2723067525633476, 0.2723067525633476]
      b: [0.00864916260396493, 0.010572229703008848]
      rt2: 0.997902
      yic: -10.4538
      aic: -3.3303
      a_se: [0.008838329504319698]
      b_se: [0.00016058834612375103, 0.0002751335753273867]
      sigma2: 0.035662326527689824
      n_samples: 1785
      method: sriv
      y0: [25.891113]
      u0: [5.664932]
      u_g:
      - fn: cos
        angle: shoulder
        coeff: 21.107079379495453
        se: 4.5614298505956
      - fn: sin
        angle: shoulder
        coeff: -5.114284847263995
        se: 4.5804418970838725
      checks:
        max_pole: 1.0
        step_speed: 0.660354
        eq19_speed: 0.746907
        speed_ratio: 0.884117
  slew:
    linear:
      structure: [2, 1, 1]
      a: [-1.832366182951459, 0.8322779376335832]
      b: [0.00804653387779196]
      rt2: 0.996628
      yic: -17.114
      aic: -0.1779
      a_se: [0.000999091993207395, 0.0009984733055709556]
      b_se: [4.489402588837836e-05]
      sigma2: 0.834180690617482
      n_samples: 1788
      method: sriv
      y0: [-49.21875]
      u0: [0.487784]
      checks:
        max_pole: 1.000525
        step_speed: 1.167479
        eq19_speed: 1.283485
        speed_ratio: 0.909616
  wrist:
    linear:
      structure: [2, 2, 1]
      a: [-1.4400682334411647, 0.44006823344116475]
      b: [0.013217457606287104, 0.04888517757751587]
      rt2: 0.993494
      yic: -11.6244
      aic: -1.9451
      a_se: [0.003934652595439866]
      b_se: [0.000388789568042032, 0.0005124824969728742]
      sigma2: 0.14249337570294632
      n_samples: 1787
      method: sriv
      y0: [-65.966797]
      u0: [1.066482]
      u_g:
      - fn: cos
        angle: wrist
        coeff: 8.610454107272362
        se: 1.473057570839833
      - fn: sin
        angle: wrist
        coeff: 0.8725709097284542
        se: 0.7856908360960804
      checks:
        max_pole: 1.0
        step_speed: 2.772769
        eq19_speed: 2.998796
        speed_ratio: 0.924627
