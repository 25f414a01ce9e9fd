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
  created: '2026-12-16T19:11:19Z'
joints:
  elbow:
    linear:
      structure: [2, 3, 1]
      a: [-1.406307054287679, 0.40630705428767894]
      b: [0.00859489524488256, 0.017514459651062735, -0.005601404946882958]
      rt2: 0.998855
      yic: -7.5148
      aic: -2.4889
      a_se: [0.039871698399638444]
      b_se: [0.0002014634448123639, 0.00040800696713779247, 0.0010232163561180532]
      sigma2: 0.08263151308607945
      n_samples: 1786
      method: sriv
      y0: [-14.868164]
      u0: [2.072499]
      u_g:
      - fn: cos
        angle: elbow
        coeff: 12.521639033028876
        se: 6.007115028392582
      - fn: sin
        angle: elbow
        coeff: -0.019276520683504203
        se: 1.1997165971216242
      checks:
        max_pole: 1.0
        step_speed: 0.863575
        eq19_speed: 0.91617
        speed_ratio: 0.942593
      integrator: true
      rt2_velocity: 0.95056
  shoulder:
    linear:
      structure: [2, 2, 3]
      a: [-1.2674032075368635, 0.26740320753686364]
      b: [0.00872520299641069, 0.010584856248048446]
      rt2: 0.996886
      yic: -10.4739
      aic: -3.3461
      a_se: [0.008721470851996113]
      b_se: [0.0001557921610844527, 0.0002658966039009158]
      sigma2: 0.035104827871665335
      n_samples: 1785
      method: sriv
      y0: [25.634766]
      u0: [5.516597]
      u_g:
      - fn: cos
        angle: shoulder
        coeff: 21.30128265414035
        se: 4.6699808021964175
      - fn: sin
        angle: shoulder
        coeff: -5.0654395284888905
        se: 4.657035417469635
      checks:
        max_pole: 1.0
        step_speed: 0.658959
        eq19_speed: 0.746907
        speed_ratio: 0.882251
      integrator: true
      rt2_velocity: 0.957889
  slew:
    linear:
      structure: [2, 2, 2]
      a: [-1.7629613143886653, 0.7629496313422088]
      b: [0.0064830576290699354, 0.004008555766766715]
      rt2: 0.998993
      yic: -14.0682
      aic: -1.3464
      a_se: [0.0013982323890256113, 0.0013971165817062146]
      b_se: [0.00015715309708654404, 0.00020017533519912738]
      sigma2: 0.2590245440104605
      n_samples: 1787
      method: sriv
      y0: [-49.047852]
      u0: [0.011444]
      checks:
        max_pole: 1.000049
        step_speed: 1.098325
        eq19_speed: 1.283485
        speed_ratio: 0.855736
  wrist:
    linear:
      structure: [2, 3, 1]
      a: [-1.4064303583946, 0.40643035839459996]
      b: [0.013972160818136039, 0.04703695913824163, 0.004389866826497356]
      rt2: 0.998326
      yic: -8.2341
      aic: -1.9669
      a_se: [0.008895252388208]
      b_se: [0.00039689180483740995, 0.0005555167588385865, 0.0008900098556806402]
      sigma2: 0.13926884510342266
      n_samples: 1786
      method: sriv
      y0: [-66.137695]
      u0: [0.741571]
      u_g:
      - fn: cos
        angle: wrist
        coeff: 8.846474730931684
        se: 1.4130669140929766
      - fn: sin
        angle: wrist
        coeff: 0.5744539883601258
        se: 0.7297888881962739
      checks:
        max_pole: 1.0
        step_speed: 2.754475
        eq19_speed: 2.998796
        speed_ratio: 0.918527
      integrator: true
      rt2_velocity: 0.975034
