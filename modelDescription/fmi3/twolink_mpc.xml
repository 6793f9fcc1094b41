<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="twolink_mpc" instantiationToken="{75921cb3-ebc4-dbd1-ec98-8392637958a4}" description="Linear MPC (MATLAB MPC Toolbox semantics) for the two-link arm: condensed QP solved with Clarabel, steady-state Kalman filter with output-disturbance integrators for offset-free tracking" version="0.1.0" generationTool="twolink 0.1.0" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="twolink_mpc" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false"/>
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
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" description="Simulation time"/>
    <Float64 name="q_meas" valueReference="1000" description="[q1_meas] Measured joint 1 angle; [q2_meas] Measured joint 2 angle" causality="input" variability="continuous" unit="rad" start="-1.5707963267948966 1.2707963267948965">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="q_ref" valueReference="1001" description="[q1_ref] Reference for joint 1 angle (held over the prediction horizon); unused when reference_file is set; [q2_ref] Reference for joint 2 angle (held over the prediction horizon); unused when reference_file is set" causality="input" variability="continuous" unit="rad" start="-1.5707963267948966 1.5707963267948966">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="tau" valueReference="2000" description="[tau1] Command for joint 1 torque (absolute: u0 + deviation), held between samples; [tau2] Command for joint 2 torque (absolute: u0 + deviation), held between samples" causality="output" variability="discrete" initial="calculated" unit="N.m">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="solve_time" valueReference="8" description="Wall time of the last QP solve" causality="output" variability="discrete" initial="calculated" unit="s"/>
    <Float64 name="slack" valueReference="9" description="Slack of the soft output bounds in the last QP (0: bounds met)" causality="output" variability="discrete" initial="calculated"/>
    <Int32 name="qp_status" valueReference="10" description="Last QP status: 1 solved, 2 reduced accuracy, &lt; 0 failed and the last move held (-1 primal infeasible, -5 max iterations, ...), 0 none yet" causality="output" variability="discrete" initial="calculated"/>
    <Int32 name="qp_iterations" valueReference="11" description="Iterations of the last QP" causality="output" variability="discrete" initial="calculated"/>
    <Float64 name="q_ref_active" valueReference="1002" description="[q1_ref_active] Reference for joint 1 angle at the last sample instant (the table&apos;s value with a reference_file, else q1_ref); [q2_ref_active] Reference for joint 2 angle at the last sample instant (the table&apos;s value with a reference_file, else q2_ref)" causality="output" variability="discrete" initial="calculated" unit="rad">
      <Dimension start="2"/>
    </Float64>
    <Int32 name="Np" valueReference="1" description="Prediction horizon (samples)" causality="parameter" variability="fixed" initial="exact" min="1" max="10000" start="100"/>
    <Int32 name="Nu" valueReference="2" description="Control horizon (free moves; the last is held to the end of the horizon)" causality="parameter" variability="fixed" initial="exact" min="1" max="10000" start="5"/>
    <Float64 name="Ts" valueReference="3" description="Controller sample time; must equal the model&apos;s ts" causality="parameter" variability="fixed" initial="exact" unit="s" min="1e-6" start="0.05"/>
    <Float64 name="ecr_weight" valueReference="4" description="Weight of the squared slack of the soft output bounds (MATLAB&apos;s ECR)" causality="parameter" variability="fixed" initial="exact" min="0.0" start="100000.0"/>
    <Float64 name="input_noise_var" valueReference="5" description="Estimator: variance of the white noise on each scaled input (enters through B); MATLAB default 1" causality="parameter" variability="fixed" initial="exact" min="0.0" start="1.0"/>
    <Float64 name="disturbance_noise_var" valueReference="6" description="Estimator: variance of the unit white noise driving each disturbance integrator (1/s discretised at Ts: noise gain Ts), scaled units; MATLAB default 1" causality="parameter" variability="fixed" initial="exact" min="1e-300" start="1.0"/>
    <Float64 name="measurement_noise_var" valueReference="7" description="Estimator: variance of the measurement noise on each scaled output; MATLAB default 1 (a smaller value trusts the measurements more: faster offset removal)" causality="parameter" variability="fixed" initial="exact" min="1e-300" start="1.0"/>
    <String name="reference_file" valueReference="12" description="CSV of the reference trajectory (fmpy&apos;s format: columns time, q1_ref, q2_ref; absolute simulation time), read at initialisation and interpolated linearly at the sample times, held before its first and after its last row; replaces the *_ref inputs. Empty: the inputs are the reference" causality="parameter" variability="fixed" initial="exact">
      <Start value=""/>
    </String>
    <Boolean name="preview" valueReference="13" description="With a reference_file: the cost at prediction step i uses the table at t_k + i*Ts (MATLAB&apos;s signal previewing); false: the table&apos;s value at t_k, held over the horizon" causality="parameter" variability="fixed" initial="exact" start="true"/>
    <String name="disturbance_model" valueReference="14" description="Estimator: where the integrated disturbances act, &quot;output&quot; (MATLAB&apos;s default: an offset on each measured output) or &quot;input&quot; (a disturbance on each input, MATLAB&apos;s setindist; the default for an integrating model)" causality="parameter" variability="fixed" initial="exact">
      <Start value="output"/>
    </String>
    <Boolean name="start_at_rest" valueReference="15" description="At the first sample, start the estimate at the model&apos;s steady state that explains the first measurement under the inputs *_start (the plant at rest where it is); false: MATLAB&apos;s nominal initial state (the plant at the model&apos;s operating point under u0)" causality="parameter" variability="fixed" initial="exact" start="false"/>
    <String name="model_path" valueReference="16" description="Model JSON written by `twolink identify` (same signals as resources/model.json); empty: resources/model.json" causality="parameter" variability="fixed" initial="exact">
      <Start value=""/>
    </String>
    <Float64 name="q_min" valueReference="1003" description="[q1_min] Soft lower bound on predicted q1 (-INF: none); [q2_min] Soft lower bound on predicted q2 (-INF: none)" causality="parameter" variability="fixed" initial="exact" unit="rad" start="-INF -INF">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="q_max" valueReference="1004" description="[q1_max] Soft upper bound on predicted q1 (INF: none); [q2_max] Soft upper bound on predicted q2 (INF: none)" causality="parameter" variability="fixed" initial="exact" unit="rad" start="INF INF">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="q_scale" valueReference="1005" description="[q1_scale] Scale factor of q1 (weights, noise and soft-bound slack act on q1/q1_scale); 0: the model file&apos;s output_span, 1 if it has none; [q2_scale] Scale factor of q2 (weights, noise and soft-bound slack act on q2/q2_scale); 0: the model file&apos;s output_span, 1 if it has none" causality="parameter" variability="fixed" initial="exact" unit="rad" min="0.0" start="0.0 0.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="wy" valueReference="1006" description="[wy1] Output weight on the scaled q1 (MATLAB default 1); [wy2] Output weight on the scaled q2 (MATLAB default 1)" causality="parameter" variability="fixed" initial="exact" min="0.0" start="1.0 1.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="tau_min" valueReference="2001" description="[tau1_min] Hard lower bound on tau1 (-INF: none); [tau2_min] Hard lower bound on tau2 (-INF: none)" causality="parameter" variability="fixed" initial="exact" unit="N.m" start="-4000.0 -4000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="tau_max" valueReference="2002" description="[tau1_max] Hard upper bound on tau1 (INF: none); [tau2_max] Hard upper bound on tau2 (INF: none)" causality="parameter" variability="fixed" initial="exact" unit="N.m" start="4000.0 4000.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="dtau_max" valueReference="2003" description="[dtau1_max] Hard bound on |change of tau1| per sample (INF: none); [dtau2_max] Hard bound on |change of tau2| per sample (INF: none)" causality="parameter" variability="fixed" initial="exact" unit="N.m" min="0.0" start="INF INF">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="tau_scale" valueReference="2004" description="[tau1_scale] Scale factor of tau1 (MATLAB&apos;s ScaleFactor: weights and noise act on tau1/tau1_scale); 0: the model file&apos;s input_span, 1 if it has none; [tau2_scale] Scale factor of tau2 (MATLAB&apos;s ScaleFactor: weights and noise act on tau2/tau2_scale); 0: the model file&apos;s input_span, 1 if it has none" causality="parameter" variability="fixed" initial="exact" unit="N.m" min="0.0" start="0.0 0.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="tau_start" valueReference="2005" description="[tau1_start] With start_at_rest: the value of tau1 holding the plant before the first sample (the last move); [tau2_start] With start_at_rest: the value of tau2 holding the plant before the first sample (the last move)" causality="parameter" variability="fixed" initial="exact" unit="N.m" start="0.0 0.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="wu" valueReference="2006" description="[wu1] Input weight on the scaled tau1 - u0 (MATLAB default 0); [wu2] Input weight on the scaled tau2 - u0 (MATLAB default 0)" causality="parameter" variability="fixed" initial="exact" min="0.0" start="0.0 0.0">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="wdu" valueReference="2007" description="[wdu1] Input-rate weight on the scaled tau1 (MATLAB default 0.1); [wdu2] Input-rate weight on the scaled tau2 (MATLAB default 0.1)" causality="parameter" variability="fixed" initial="exact" min="0.0" start="0.1 0.1">
      <Dimension start="2"/>
    </Float64>
    <Boolean name="preview_input" valueReference="99" description="Track r_preview (the references of the horizon&apos;s 100 steps, set by the master) instead of holding the *_ref inputs; requires Np = 100 and no reference_file" causality="parameter" variability="fixed" initial="exact" start="false"/>
    <Float64 name="r_preview" valueReference="3000" description="With preview_input: row i is the reference for prediction step i, at t0 + (k+i)*Ts for the sample at t_k = t0 + k*Ts (columns q1_ref, q2_ref), set by the master at every sample. Start: the references&apos; start values" causality="input" variability="continuous" unit="rad" start="-1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 1.5707963267948966">
      <Dimension start="100"/>
      <Dimension start="2"/>
    </Float64>
    <Float64 name="A" valueReference="10000" description="State matrix A of x[k+1] = A x[k] + B (u[k] - u0), 4 x 4, row-major; start: resources/model.json&apos;s. Changing any of A, B, C, D makes the controller use resources/model.json&apos;s model with these matrices (its ts, u0, y0, signals and spans), checked at initialisation as a model file is; refused with a model_path" causality="parameter" variability="fixed" initial="exact" start="0.9600932948785281 -0.060312965738773025 -0.15681404462316226 -0.01760883427675569 0.04514629829866035 1.012716358220097 -0.03810894856696959 0.15614594285364547 0.08674680347231638 0.0997681189361116 0.9013202606415113 -0.03639056841674967 -0.016510423622448946 -0.011920486559761426 0.03328019354749298 0.982972049748728">
      <Dimension start="4"/>
      <Dimension start="4"/>
    </Float64>
    <Float64 name="B" valueReference="50000" description="Input matrix B of x[k+1] = A x[k] + B (u[k] - u0), 4 x 2, row-major; start: resources/model.json&apos;s. Changing any of A, B, C, D makes the controller use resources/model.json&apos;s model with these matrices (its ts, u0, y0, signals and spans), checked at initialisation as a model file is; refused with a model_path" causality="parameter" variability="fixed" initial="exact" start="0.0010869331106753747 -0.0016603277544036952 0.00028476877560540566 0.0007618377715279349 -0.0009121866484758447 0.001341101142011248 -1.100164437418165e-6 0.00107596380919266">
      <Dimension start="4"/>
      <Dimension start="2"/>
    </Float64>
    <Float64 name="C" valueReference="90000" description="Output matrix C of y[k] = C x[k] + D (u[k] - u0) + y0, 2 x 4, row-major; start: resources/model.json&apos;s. Changing any of A, B, C, D makes the controller use resources/model.json&apos;s model with these matrices (its ts, u0, y0, signals and spans), checked at initialisation as a model file is; refused with a model_path" causality="parameter" variability="fixed" initial="exact" start="0.02222940860503178 0.03619958765105038 0.026384574447759795 -0.030444691285683674 -0.0504799940381957 0.013874426969010435 -0.04638383660014017 -0.02133030929738898">
      <Dimension start="2"/>
      <Dimension start="4"/>
    </Float64>
    <Float64 name="D" valueReference="130000" description="Feed-through matrix D of y[k] = C x[k] + D (u[k] - u0) + y0, 2 x 2, row-major; start: resources/model.json&apos;s. Changing any of A, B, C, D makes the controller use resources/model.json&apos;s model with these matrices (its ts, u0, y0, signals and spans), checked at initialisation as a model file is; refused with a model_path" causality="parameter" variability="fixed" initial="exact" start="0.0 0.0 0.0 0.0">
      <Dimension start="2"/>
      <Dimension start="2"/>
    </Float64>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2000" dependencies="1000 1001 3000"/>
    <Output valueReference="8" dependencies="1000 1001 3000"/>
    <Output valueReference="9" dependencies="1000 1001 3000"/>
    <Output valueReference="10" dependencies="1000 1001 3000"/>
    <Output valueReference="11" dependencies="1000 1001 3000"/>
    <Output valueReference="1002" dependencies="1000 1001 3000"/>
    <InitialUnknown valueReference="2000" dependencies="1 2 3 4 5 6 7 12 13 14 15 16 99 1000 1001 1003 1004 1005 1006 2001 2002 2003 2004 2005 2006 2007 3000 10000 50000 90000 130000"/>
    <InitialUnknown valueReference="8" dependencies="1 2 3 4 5 6 7 12 13 14 15 16 99 1000 1001 1003 1004 1005 1006 2001 2002 2003 2004 2005 2006 2007 3000 10000 50000 90000 130000"/>
    <InitialUnknown valueReference="9" dependencies="1 2 3 4 5 6 7 12 13 14 15 16 99 1000 1001 1003 1004 1005 1006 2001 2002 2003 2004 2005 2006 2007 3000 10000 50000 90000 130000"/>
    <InitialUnknown valueReference="10" dependencies="1 2 3 4 5 6 7 12 13 14 15 16 99 1000 1001 1003 1004 1005 1006 2001 2002 2003 2004 2005 2006 2007 3000 10000 50000 90000 130000"/>
    <InitialUnknown valueReference="11" dependencies="1 2 3 4 5 6 7 12 13 14 15 16 99 1000 1001 1003 1004 1005 1006 2001 2002 2003 2004 2005 2006 2007 3000 10000 50000 90000 130000"/>
    <InitialUnknown valueReference="1002" dependencies="1 2 3 4 5 6 7 12 13 14 15 16 99 1000 1001 1003 1004 1005 1006 2001 2002 2003 2004 2005 2006 2007 3000 10000 50000 90000 130000"/>
  </ModelStructure>
  <Annotations>
    <Annotation type="twolink">
      <ControllerSignals>
        <Measured signal="q1" measurement="q_meas[1]" reference="q_ref[1]" referenceActive="q_ref_active[1]" min="q_min[1]" max="q_max[1]" scale="q_scale[1]" weight="wy[1]"/>
        <Measured signal="q2" measurement="q_meas[2]" reference="q_ref[2]" referenceActive="q_ref_active[2]" min="q_min[2]" max="q_max[2]" scale="q_scale[2]" weight="wy[2]"/>
        <Manipulated signal="tau1" command="tau[1]" min="tau_min[1]" max="tau_max[1]" rateMax="dtau_max[1]" scale="tau_scale[1]" start="tau_start[1]" weight="wu[1]" rateWeight="wdu[1]"/>
        <Manipulated signal="tau2" command="tau[2]" min="tau_min[2]" max="tau_max[2]" rateMax="dtau_max[2]" scale="tau_scale[2]" start="tau_start[2]" weight="wu[2]" rateWeight="wdu[2]"/>
      </ControllerSignals>
    </Annotation>
  </Annotations>
</fmiModelDescription>
