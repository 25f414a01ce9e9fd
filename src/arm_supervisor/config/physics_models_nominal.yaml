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
  created: '2026-12-16T19:03:43Z'
joints:
  elbow:
    linear:
      structure: [2, 2, 1]
      a: [-1.2751147122760749, 0.27511471227607487]
      b: [0.016628861055397563, 0.009789639349044471]
      rt2: 0.999832
      yic: -13.3242
      aic: -4.2476
      a_se: [0.004459045548916669]
      b_se: [8.818233379393209e-05, 0.00017242523708060602]
      sigma2: 0.014250412221079482
      n_samples: 1787
      method: sriv
      y0: [-12.817383]
      u0: [-0.500207]
      u_g:
      - fn: cos
        angle: elbow
        coeff: 13.293758624855242
        se: 2.858717823366847
      - fn: sin
        angle: elbow
        coeff: 0.07566357666137946
        se: 0.500219426894291
      checks:
        max_pole: 1.0
        step_speed: 0.911127
        eq19_speed: 0.91617
        speed_ratio: 0.994495
  shoulder:
    linear:
      structure: [2, 2, 3]
      a: [-1.274588261243935, 0.27458826124393504]
      b: [0.012802852243940399, 0.007464173710886471]
      rt2: 0.936174
      yic: -10.5635
      aic: -3.6079
      a_se: [0.009032378422089498]
      b_se: [0.00013937845615061097, 0.0002785933167232593]
      sigma2: 0.027018295214986974
      n_samples: 1785
      method: sriv
      y0: [25.12207]
      u0: [18.640596]
      u_g:
      - fn: cos
        angle: shoulder
        coeff: 4.1093602753491005
        se: 3.8125028594736112
      - fn: sin
        angle: shoulder
        coeff: -13.852989922640697
        se: 4.178663193541823
      checks:
        max_pole: 1.0
        step_speed: 0.698466
        eq19_speed: 0.746907
        speed_ratio: 0.935145
  slew:
    linear:
      structure: [2, 3, 1]
      a: [-1.7775356631398795, 0.7775158115784334]
      b: [0.0030375590734036018, 0.0027252957907006785, 0.005362205280159139]
      rt2: 0.99985
      yic: -14.5484
      aic: -3.0621
      a_se: [0.000545130179598345, 0.0005446345210251856]
      b_se: [0.0001453651315555753, 0.0003058564124088433, 0.00018420241485266986]
      sigma2: 0.04652715462590784
      n_samples: 1787
      method: sriv
      y0: [-50.415039]
      u0: [0.047677]
      checks:
        max_pole: 1.000089
        step_speed: 1.234338
        eq19_speed: 1.283485
        speed_ratio: 0.961709
  wrist:
    linear:
      structure: [2, 3, 1]
      a: [-1.4575036340448217, 0.45750363404482175]
      b: [0.020192101565160606, 0.038349065544238885, 0.005207544489367492]
      rt2: 0.999103
      yic: -11.4434
      aic: -3.2822
      a_se: [0.0039590306770983545]
      b_se: [0.00020397194867869607, 0.0002873543460086203, 0.00040642976492348017]
      sigma2: 0.037377654451588596
      n_samples: 1786
      method: sriv
      y0: [-65.197754]
      u0: [0.559234]
      u_g:
      - fn: cos
        angle: wrist
        coeff: 7.382927917949154
        se: 0.8281502677763377
      - fn: sin
        angle: wrist
        coeff: 0.4573574872546707
        se: 0.4414250487571222
      checks:
        max_pole: 1.0
        step_speed: 2.937734
        eq19_speed: 2.998796
        speed_ratio: 0.979638
