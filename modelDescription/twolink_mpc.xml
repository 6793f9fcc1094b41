<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="twolink_mpc" guid="{e9b0862c-8a48-4760-039f-48f3e813e155}" description="Linear MPC (MATLAB MPC Toolbox semantics) for the two-link arm: condensed QP solved with Clarabel, steady-state Kalman filter with output-disturbance integrators for offset-free tracking" version="0.1.0" generationTool="twolink 0.1.0" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="twolink_mpc" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>
  <UnitDefinitions>
    <Unit name="s">
      <BaseUnit s="1"/>
    </Unit>
    <Unit name="rad">
      <BaseUnit rad="1"/>
    </Unit>
    <Unit name="N.m">
      <BaseUnit kg="1" m="2" s="-2"/>
    </Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusError" description="Errors: illegal calls, bad arguments, failed steps"/>
    <Category name="logStatusWarning" description="Warnings: recoverable problems (e.g. a QP that did not converge)"/>
    <Category name="logEvents" description="Debug messages: initialisation, resets, state handling"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="5.0" tolerance="1e-6" stepSize="0.05"/>
  <VendorAnnotations>
    <Tool name="twolink">
      <ControllerSignals>
        <Measured signal="q1" measurement="q1_meas" reference="q1_ref" referenceActive="q1_ref_active" min="q1_min" max="q1_max" scale="q1_scale" weight="wy1"/>
        <Measured signal="q2" measurement="q2_meas" reference="q2_ref" referenceActive="q2_ref_active" min="q2_min" max="q2_max" scale="q2_scale" weight="wy2"/>
        <Manipulated signal="tau1" command="tau1" min="tau1_min" max="tau1_max" rateMax="dtau1_max" scale="tau1_scale" start="tau1_start" weight="wu1" rateWeight="wdu1"/>
        <Manipulated signal="tau2" command="tau2" min="tau2_min" max="tau2_max" rateMax="dtau2_max" scale="tau2_scale" start="tau2_start" weight="wu2" rateWeight="wdu2"/>
      </ControllerSignals>
    </Tool>
  </VendorAnnotations>
  <ModelVariables>
    <!-- index 1 -->
    <ScalarVariable name="q1_meas" valueReference="1000" description="Measured joint 1 angle" causality="input" variability="continuous">
      <Real unit="rad" start="-1.5707963267948966"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="q2_meas" valueReference="1016" description="Measured joint 2 angle" causality="input" variability="continuous">
      <Real unit="rad" start="1.2707963267948965"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="q1_ref" valueReference="1001" description="Reference for joint 1 angle (held over the prediction horizon); unused when reference_file is set" causality="input" variability="continuous">
      <Real unit="rad" start="-1.5707963267948966"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="q2_ref" valueReference="1017" description="Reference for joint 2 angle (held over the prediction horizon); unused when reference_file is set" causality="input" variability="continuous">
      <Real unit="rad" start="1.5707963267948966"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="tau1" valueReference="2000" description="Command for joint 1 torque (absolute: u0 + deviation), held between samples" causality="output" variability="discrete" initial="calculated">
      <Real unit="N.m"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="tau2" valueReference="2016" description="Command for joint 2 torque (absolute: u0 + deviation), held between samples" causality="output" variability="discrete" initial="calculated">
      <Real unit="N.m"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="solve_time" valueReference="8" description="Wall time of the last QP solve" causality="output" variability="discrete" initial="calculated">
      <Real unit="s"/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="slack" valueReference="9" description="Slack of the soft output bounds in the last QP (0: bounds met)" causality="output" variability="discrete" initial="calculated">
      <Real/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="qp_status" valueReference="10" description="Last QP status: 1 solved, 2 reduced accuracy, &lt; 0 failed and the last move held (-1 primal infeasible, -5 max iterations, ...), 0 none yet" causality="output" variability="discrete" initial="calculated">
      <Integer/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="qp_iterations" valueReference="11" description="Iterations of the last QP" causality="output" variability="discrete" initial="calculated">
      <Integer/>
    </ScalarVariable>
    <!-- index 11 -->
    <ScalarVariable name="q1_ref_active" valueReference="1002" description="Reference for joint 1 angle at the last sample instant (the table&apos;s value with a reference_file, else q1_ref)" causality="output" variability="discrete" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 12 -->
    <ScalarVariable name="q2_ref_active" valueReference="1018" description="Reference for joint 2 angle at the last sample instant (the table&apos;s value with a reference_file, else q2_ref)" causality="output" variability="discrete" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 13 -->
    <ScalarVariable name="Np" valueReference="1" description="Prediction horizon (samples)" causality="parameter" variability="fixed" initial="exact">
      <Integer min="1" max="10000" start="100"/>
    </ScalarVariable>
    <!-- index 14 -->
    <ScalarVariable name="Nu" valueReference="2" description="Control horizon (free moves; the last is held to the end of the horizon)" causality="parameter" variability="fixed" initial="exact">
      <Integer min="1" max="10000" start="5"/>
    </ScalarVariable>
    <!-- index 15 -->
    <ScalarVariable name="Ts" valueReference="3" description="Controller sample time; must equal the model&apos;s ts" causality="parameter" variability="fixed" initial="exact">
      <Real unit="s" min="1e-6" start="0.05"/>
    </ScalarVariable>
    <!-- index 16 -->
    <ScalarVariable name="ecr_weight" valueReference="4" description="Weight of the squared slack of the soft output bounds (MATLAB&apos;s ECR)" causality="parameter" variability="fixed" initial="exact">
      <Real min="0.0" start="100000.0"/>
    </ScalarVariable>
    <!-- index 17 -->
    <ScalarVariable name="input_noise_var" valueReference="5" description="Estimator: variance of the white noise on each scaled input (enters through B); MATLAB default 1" causality="parameter" variability="fixed" initial="exact">
      <Real min="0.0" start="1.0"/>
    </ScalarVariable>
    <!-- index 18 -->
    <ScalarVariable name="disturbance_noise_var" valueReference="6" description="Estimator: variance of the unit white noise driving each disturbance integrator (1/s discretised at Ts: noise gain Ts), scaled units; MATLAB default 1" causality="parameter" variability="fixed" initial="exact">
      <Real min="1e-300" start="1.0"/>
    </ScalarVariable>
    <!-- index 19 -->
    <ScalarVariable name="measurement_noise_var" valueReference="7" description="Estimator: variance of the measurement noise on each scaled output; MATLAB default 1 (a smaller value trusts the measurements more: faster offset removal)" causality="parameter" variability="fixed" initial="exact">
      <Real min="1e-300" start="1.0"/>
    </ScalarVariable>
    <!-- index 20 -->
    <ScalarVariable name="reference_file" valueReference="12" description="CSV of the reference trajectory (fmpy&apos;s format: columns time, q1_ref, q2_ref; absolute simulation time), read at initialisation and interpolated linearly at the sample times, held before its first and after its last row; replaces the *_ref inputs. Empty: the inputs are the reference" causality="parameter" variability="fixed" initial="exact">
      <String start=""/>
    </ScalarVariable>
    <!-- index 21 -->
    <ScalarVariable name="preview" valueReference="13" description="With a reference_file: the cost at prediction step i uses the table at t_k + i*Ts (MATLAB&apos;s signal previewing); false: the table&apos;s value at t_k, held over the horizon" causality="parameter" variability="fixed" initial="exact">
      <Boolean start="true"/>
    </ScalarVariable>
    <!-- index 22 -->
    <ScalarVariable name="disturbance_model" valueReference="14" description="Estimator: where the integrated disturbances act, &quot;output&quot; (MATLAB&apos;s default: an offset on each measured output) or &quot;input&quot; (a disturbance on each input, MATLAB&apos;s setindist; the default for an integrating model)" causality="parameter" variability="fixed" initial="exact">
      <String start="output"/>
    </ScalarVariable>
    <!-- index 23 -->
    <ScalarVariable name="start_at_rest" valueReference="15" description="At the first sample, start the estimate at the model&apos;s steady state that explains the first measurement under the inputs *_start (the plant at rest where it is); false: MATLAB&apos;s nominal initial state (the plant at the model&apos;s operating point under u0)" causality="parameter" variability="fixed" initial="exact">
      <Boolean start="false"/>
    </ScalarVariable>
    <!-- index 24 -->
    <ScalarVariable name="model_path" valueReference="16" description="Model JSON written by `twolink identify` (same signals as resources/model.json); empty: resources/model.json" causality="parameter" variability="fixed" initial="exact">
      <String start=""/>
    </ScalarVariable>
    <!-- index 25 -->
    <ScalarVariable name="q1_min" valueReference="1003" description="Soft lower bound on predicted q1 (-INF: none)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad" start="-INF"/>
    </ScalarVariable>
    <!-- index 26 -->
    <ScalarVariable name="q1_max" valueReference="1004" description="Soft upper bound on predicted q1 (INF: none)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad" start="INF"/>
    </ScalarVariable>
    <!-- index 27 -->
    <ScalarVariable name="q1_scale" valueReference="1005" description="Scale factor of q1 (weights, noise and soft-bound slack act on q1/q1_scale); 0: the model file&apos;s output_span, 1 if it has none" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad" min="0.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 28 -->
    <ScalarVariable name="wy1" valueReference="1006" description="Output weight on the scaled q1 (MATLAB default 1)" causality="parameter" variability="fixed" initial="exact">
      <Real min="0.0" start="1.0"/>
    </ScalarVariable>
    <!-- index 29 -->
    <ScalarVariable name="q2_min" valueReference="1019" description="Soft lower bound on predicted q2 (-INF: none)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad" start="-INF"/>
    </ScalarVariable>
    <!-- index 30 -->
    <ScalarVariable name="q2_max" valueReference="1020" description="Soft upper bound on predicted q2 (INF: none)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad" start="INF"/>
    </ScalarVariable>
    <!-- index 31 -->
    <ScalarVariable name="q2_scale" valueReference="1021" description="Scale factor of q2 (weights, noise and soft-bound slack act on q2/q2_scale); 0: the model file&apos;s output_span, 1 if it has none" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad" min="0.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 32 -->
    <ScalarVariable name="wy2" valueReference="1022" description="Output weight on the scaled q2 (MATLAB default 1)" causality="parameter" variability="fixed" initial="exact">
      <Real min="0.0" start="1.0"/>
    </ScalarVariable>
    <!-- index 33 -->
    <ScalarVariable name="tau1_min" valueReference="2001" description="Hard lower bound on tau1 (-INF: none)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.m" start="-4000.0"/>
    </ScalarVariable>
    <!-- index 34 -->
    <ScalarVariable name="tau1_max" valueReference="2002" description="Hard upper bound on tau1 (INF: none)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.m" start="4000.0"/>
    </ScalarVariable>
    <!-- index 35 -->
    <ScalarVariable name="dtau1_max" valueReference="2003" description="Hard bound on |change of tau1| per sample (INF: none)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.m" min="0.0" start="INF"/>
    </ScalarVariable>
    <!-- index 36 -->
    <ScalarVariable name="tau1_scale" valueReference="2004" description="Scale factor of tau1 (MATLAB&apos;s ScaleFactor: weights and noise act on tau1/tau1_scale); 0: the model file&apos;s input_span, 1 if it has none" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.m" min="0.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 37 -->
    <ScalarVariable name="tau1_start" valueReference="2005" description="With start_at_rest: the value of tau1 holding the plant before the first sample (the last move)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.m" start="0.0"/>
    </ScalarVariable>
    <!-- index 38 -->
    <ScalarVariable name="wu1" valueReference="2006" description="Input weight on the scaled tau1 - u0 (MATLAB default 0)" causality="parameter" variability="fixed" initial="exact">
      <Real min="0.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 39 -->
    <ScalarVariable name="wdu1" valueReference="2007" description="Input-rate weight on the scaled tau1 (MATLAB default 0.1)" causality="parameter" variability="fixed" initial="exact">
      <Real min="0.0" start="0.1"/>
    </ScalarVariable>
    <!-- index 40 -->
    <ScalarVariable name="tau2_min" valueReference="2017" description="Hard lower bound on tau2 (-INF: none)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.m" start="-4000.0"/>
    </ScalarVariable>
    <!-- index 41 -->
    <ScalarVariable name="tau2_max" valueReference="2018" description="Hard upper bound on tau2 (INF: none)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.m" start="4000.0"/>
    </ScalarVariable>
    <!-- index 42 -->
    <ScalarVariable name="dtau2_max" valueReference="2019" description="Hard bound on |change of tau2| per sample (INF: none)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.m" min="0.0" start="INF"/>
    </ScalarVariable>
    <!-- index 43 -->
    <ScalarVariable name="tau2_scale" valueReference="2020" description="Scale factor of tau2 (MATLAB&apos;s ScaleFactor: weights and noise act on tau2/tau2_scale); 0: the model file&apos;s input_span, 1 if it has none" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.m" min="0.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 44 -->
    <ScalarVariable name="tau2_start" valueReference="2021" description="With start_at_rest: the value of tau2 holding the plant before the first sample (the last move)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.m" start="0.0"/>
    </ScalarVariable>
    <!-- index 45 -->
    <ScalarVariable name="wu2" valueReference="2022" description="Input weight on the scaled tau2 - u0 (MATLAB default 0)" causality="parameter" variability="fixed" initial="exact">
      <Real min="0.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 46 -->
    <ScalarVariable name="wdu2" valueReference="2023" description="Input-rate weight on the scaled tau2 (MATLAB default 0.1)" causality="parameter" variability="fixed" initial="exact">
      <Real min="0.0" start="0.1"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="5" dependencies="1 2 3 4"/>
      <Unknown index="6" dependencies="1 2 3 4"/>
      <Unknown index="7" dependencies="1 2 3 4"/>
      <Unknown index="8" dependencies="1 2 3 4"/>
      <Unknown index="9" dependencies="1 2 3 4"/>
      <Unknown index="10" dependencies="1 2 3 4"/>
      <Unknown index="11" dependencies="1 2 3 4"/>
      <Unknown index="12" dependencies="1 2 3 4"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="5" dependencies="1 2 3 4 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46"/>
      <Unknown index="6" dependencies="1 2 3 4 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46"/>
      <Unknown index="7" dependencies="1 2 3 4 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46"/>
      <Unknown index="8" dependencies="1 2 3 4 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46"/>
      <Unknown index="9" dependencies="1 2 3 4 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46"/>
      <Unknown index="10" dependencies="1 2 3 4 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46"/>
      <Unknown index="11" dependencies="1 2 3 4 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46"/>
      <Unknown index="12" dependencies="1 2 3 4 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
