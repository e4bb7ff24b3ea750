/* FMI 3.0 Co-Simulation and Model Exchange wrapper around the cm_model interface.
 *
 * Variables are Float64 (the independent variable `time` included), Float32,
 * the integer types and Boolean, each value held as a double (cm_vr_types
 * gives each value reference's type), and String as text in inst->s. Model
 * Exchange is offered where fmu.toml's interfaces list it (CM_MODEL_EXCHANGE).
 * Binary variables, Scheduled Execution, clocks and FMU state are not offered;
 * their entry points exist because importers resolve them all, and each one
 * reports an error through the logger.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "cm_model.h"

static void fmi3_forward_log(cm_instance *inst, cm_status status,
                             const char *category, const char *message) {
    fmi3LogMessageCallback log = (fmi3LogMessageCallback)inst->callbacks;
    if (log) {
        log(inst->env, (fmi3Status)status, category, message);
    }
}

#define INST ((cm_instance *)instance)
#define CHECK_INSTANCE() if (!instance) return fmi3Error
#define NOT_OFFERED(call)                                                               \
    CHECK_INSTANCE();                                                                   \
    cm_log(INST, CM_ERROR, "logStatusError", call " is not supported by this FMU");   \
    return fmi3Error

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                               size_t nCategories, const fmi3String categories[]) {
    CHECK_INSTANCE();
    INST->logging_on = loggingOn;
    return fmi3OK;
}

/* A new instance with the importer's logger, or NULL (logged) on a token mismatch. */
static cm_instance *new_instance(fmi3String instanceName, fmi3String instantiationToken, fmi3Boolean loggingOn,
                                 fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage) {
    cm_instance *inst = (cm_instance *)calloc(1, sizeof(cm_instance));
    if (!inst) return NULL;
    strncpy(inst->name, instanceName ? instanceName : "instance", sizeof inst->name - 1);
    inst->callbacks = (const void *)logMessage;
    inst->env = instanceEnvironment;
    inst->log = fmi3_forward_log;
    inst->logging_on = loggingOn;
    if (!instantiationToken || strcmp(instantiationToken, CM_GUID) != 0) {
        cm_log(inst, CM_ERROR, "logStatusError",
               "instantiation token mismatch: expected %s, got %s", CM_GUID,
               instantiationToken ? instantiationToken : "(null)");
        free(inst);
        return NULL;
    }
    cm_set_defaults(inst);
    return inst;
}

/* An instantiation the build does not offer: logged, NULL. */
static fmi3Instance not_offered(fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage, const char *what) {
    if (logMessage) {
        char message[128];
        snprintf(message, sizeof message, "%s is not supported by this FMU", what);
        logMessage(env, fmi3Error, "logStatusError", message);
    }
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    if (!CM_CO_SIMULATION) return not_offered(instanceEnvironment, logMessage, "Co-Simulation");
    if (eventModeUsed) return not_offered(instanceEnvironment, logMessage, "Co-Simulation's event mode");
    return new_instance(instanceName, instantiationToken, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateModelExchange(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage) {
    if (!CM_MODEL_EXCHANGE) return not_offered(instanceEnvironment, logMessage, "Model Exchange");
    return new_instance(instanceName, instantiationToken, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    if (logMessage) {
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "Scheduled Execution is not supported by this FMU");
    }
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    CHECK_INSTANCE();
    INST->time = startTime;
    INST->r[VR_time] = startTime;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    CHECK_INSTANCE();
    return (fmi3Status)cm_finish_initialization(INST);
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    CHECK_INSTANCE();
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    CHECK_INSTANCE();
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    CHECK_INSTANCE();
    cm_set_defaults(INST);
    return fmi3OK;
}

/* The number of values `vr` holds if every reference is a known variable of `type` and
 * nValues counts them (an array's one reference holds all its elements); else logs it. */
static int references_ok(cm_instance *inst, const char *call, const fmi3ValueReference vr[], size_t nvr,
                         size_t nValues, cm_type type) {
    size_t bad = 0;
    long total = cm_count_values(vr, nvr, type, &bad);
    if (total >= 0 && (size_t)total == nValues) return 1;
    if (total < 0) {
        cm_log(inst, CM_ERROR, "logStatusError", "%s: %u is not the value reference of a variable of its type",
               call, vr[bad]);
    } else {
        cm_log(inst, CM_ERROR, "logStatusError", "%s: nValues is %zu, the references hold %ld values", call,
               nValues, total);
    }
    return 0;
}

/* Get and Set for one FMI type, each value held as a double (cm_vr_counts walks arrays). */
#define TYPED_ACCESSORS(NAME, CTYPE, CODE, FROM_DOUBLE)                                           \
    fmi3Status fmi3Get##NAME(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,  \
                             CTYPE values[], size_t nValues) {                                  \
        size_t i, j, k = 0;                                                                     \
        cm_status status;                                                                       \
        CHECK_INSTANCE();                                                                       \
        if (!references_ok(INST, "fmi3Get" #NAME, vr, nvr, nValues, CODE)) return fmi3Error;    \
        status = cm_refresh_outputs(INST);                                                      \
        if (status > CM_WARNING) return (fmi3Status)status;                                     \
        for (i = 0; i < nvr; i++)                                                               \
            for (j = 0; j < cm_vr_counts[vr[i]]; j++) values[k++] = FROM_DOUBLE(INST->r[vr[i] + j]); \
        return (fmi3Status)status;                                                              \
    }                                                                                           \
    fmi3Status fmi3Set##NAME(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,  \
                             const CTYPE values[], size_t nValues) {                            \
        size_t i, j, k = 0;                                                                     \
        CHECK_INSTANCE();                                                                       \
        if (!references_ok(INST, "fmi3Set" #NAME, vr, nvr, nValues, CODE)) return fmi3Error;    \
        for (i = 0; i < nvr; i++)                                                               \
            for (j = 0; j < cm_vr_counts[vr[i]]; j++) INST->r[vr[i] + j] = (double)values[k++]; \
        INST->inputs_changed = 1;                                                               \
        return fmi3OK;                                                                          \
    }

#define AS_IS(x) (x)
#define AS_BOOLEAN(x) ((x) != 0.0 ? fmi3True : fmi3False)
TYPED_ACCESSORS(Float64, fmi3Float64, CM_FLOAT64, AS_IS)
TYPED_ACCESSORS(Float32, fmi3Float32, CM_FLOAT32, (fmi3Float32))
TYPED_ACCESSORS(Int8, fmi3Int8, CM_INT8, (fmi3Int8))
TYPED_ACCESSORS(UInt8, fmi3UInt8, CM_UINT8, (fmi3UInt8))
TYPED_ACCESSORS(Int16, fmi3Int16, CM_INT16, (fmi3Int16))
TYPED_ACCESSORS(UInt16, fmi3UInt16, CM_UINT16, (fmi3UInt16))
TYPED_ACCESSORS(Int32, fmi3Int32, CM_INT32, (fmi3Int32))
TYPED_ACCESSORS(UInt32, fmi3UInt32, CM_UINT32, (fmi3UInt32))
TYPED_ACCESSORS(Int64, fmi3Int64, CM_INT64, (fmi3Int64))
TYPED_ACCESSORS(UInt64, fmi3UInt64, CM_UINT64, (fmi3UInt64))
TYPED_ACCESSORS(Boolean, fmi3Boolean, CM_BOOLEAN, AS_BOOLEAN)

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    cm_status status;
    CHECK_INSTANCE();
    if (!INST->initialized) {
        cm_log(INST, CM_ERROR, "logStatusError", "fmi3DoStep called before initialization");
        return fmi3Error;
    }
    status = cm_step(INST, currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = INST->terminate_requested ? fmi3True : fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = INST->time;
    return (fmi3Status)status;
}

/* String variables: text in inst->s, one value per reference (no String arrays). */
fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3String values[],
                         size_t nValues) {
    size_t i;
    cm_status status;
    CHECK_INSTANCE();
    if (!references_ok(INST, "fmi3GetString", vr, nvr, nValues, CM_STRING)) return fmi3Error;
    status = cm_refresh_outputs(INST);
    if (status > CM_WARNING) return (fmi3Status)status;
    for (i = 0; i < nvr; i++) values[i] = INST->s[cm_vr_slots[vr[i]]];  /* valid until the next call */
    return (fmi3Status)status;
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const fmi3String values[], size_t nValues) {
    size_t i;
    CHECK_INSTANCE();
    if (!references_ok(INST, "fmi3SetString", vr, nvr, nValues, CM_STRING)) return fmi3Error;
    for (i = 0; i < nvr; i++) {
        if (cm_set_text(INST, vr[i], values[i]) != CM_OK) return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    NOT_OFFERED("fmi3GetBinary");
}
fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    NOT_OFFERED("fmi3SetBinary");
}
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    NOT_OFFERED("fmi3GetClock");
}
fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    NOT_OFFERED("fmi3SetClock");
}
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference vr,
                                               size_t *nDependencies) {
    NOT_OFFERED("fmi3GetNumberOfVariableDependencies");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    NOT_OFFERED("fmi3GetVariableDependencies");
}
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *s) { NOT_OFFERED("fmi3GetFMUState"); }
fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState s) { NOT_OFFERED("fmi3SetFMUState"); }
fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *s) { NOT_OFFERED("fmi3FreeFMUState"); }
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState s, size_t *size) {
    NOT_OFFERED("fmi3SerializedFMUStateSize");
}
fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState s, fmi3Byte b[],
                                 size_t size) {
    NOT_OFFERED("fmi3SerializeFMUState");
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte b[], size_t size,
                                   fmi3FMUState *s) {
    NOT_OFFERED("fmi3DeserializeFMUState");
}
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference u[],
                                        size_t nu, const fmi3ValueReference k[], size_t nk,
                                        const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    NOT_OFFERED("fmi3GetDirectionalDerivative");
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference u[],
                                    size_t nu, const fmi3ValueReference k[], size_t nk,
                                    const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    NOT_OFFERED("fmi3GetAdjointDerivative");
}
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) { NOT_OFFERED("fmi3EnterConfigurationMode"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) { NOT_OFFERED("fmi3ExitConfigurationMode"); }
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    NOT_OFFERED("fmi3GetIntervalDecimal");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    NOT_OFFERED("fmi3GetIntervalFraction");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                               size_t nvr, fmi3Float64 shifts[]) {
    NOT_OFFERED("fmi3GetShiftDecimal");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                size_t nvr, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    NOT_OFFERED("fmi3GetShiftFraction");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, const fmi3Float64 intervals[]) {
    NOT_OFFERED("fmi3SetIntervalDecimal");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    NOT_OFFERED("fmi3SetIntervalFraction");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                               size_t nvr, const fmi3Float64 shifts[]) {
    NOT_OFFERED("fmi3SetShiftDecimal");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                size_t nvr, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    NOT_OFFERED("fmi3SetShiftFraction");
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) { NOT_OFFERED("fmi3EvaluateDiscreteStates"); }
#if CM_MODEL_EXCHANGE
/* Model Exchange: the importer's solver owns the continuous states between events. */

/* Whether the importer's count n is the model's; else logs it. */
static int count_ok(cm_instance *inst, const char *call, size_t n, size_t expected) {
    if (n == expected) return 1;
    cm_log(inst, CM_ERROR, "logStatusError", "%s: n is %zu, the model has %zu", call, n, expected);
    return 0;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    cm_event_info event;
    cm_status status;
    CHECK_INSTANCE();
    status = cm_event_update(INST, &event);
    *discreteStatesNeedUpdate = fmi3False;  /* one update reaches the fixed point */
    *terminateSimulation = INST->terminate_requested ? fmi3True : fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = event.values_changed ? fmi3True : fmi3False;
    *nextEventTimeDefined = event.next_time_defined ? fmi3True : fmi3False;
    *nextEventTime = event.next_time;
    return (fmi3Status)status;
}
fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    CHECK_INSTANCE();
    return fmi3OK;
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    CHECK_INSTANCE();
    return fmi3OK;
}
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    CHECK_INSTANCE();
    *enterEventMode = fmi3False;
    *terminateSimulation = INST->terminate_requested ? fmi3True : fmi3False;
    return fmi3OK;
}
fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    CHECK_INSTANCE();
    cm_set_time(INST, time);
    return fmi3OK;
}
fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx) {
    CHECK_INSTANCE();
    if (!count_ok(INST, "fmi3SetContinuousStates", nx, CM_NUM_STATES)) return fmi3Error;
    cm_set_states(INST, x);
    return fmi3OK;
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[], size_t nx) {
    CHECK_INSTANCE();
    if (!count_ok(INST, "fmi3GetContinuousStateDerivatives", nx, CM_NUM_STATES)) return fmi3Error;
    cm_get_derivatives(INST, dx);
    return fmi3OK;
}
fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 z[], size_t nz) {
    CHECK_INSTANCE();
    if (!count_ok(INST, "fmi3GetEventIndicators", nz, CM_NUM_EVENT_INDICATORS)) return fmi3Error;
    cm_get_event_indicators(INST, z);
    return fmi3OK;
}
fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx) {
    CHECK_INSTANCE();
    if (!count_ok(INST, "fmi3GetContinuousStates", nx, CM_NUM_STATES)) return fmi3Error;
    memcpy(x, INST->x, sizeof(double) * nx);
    return fmi3OK;
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 n[], size_t nx) {
    size_t i;
    CHECK_INSTANCE();
    if (!count_ok(INST, "fmi3GetNominalsOfContinuousStates", nx, CM_NUM_STATES)) return fmi3Error;
    for (i = 0; i < nx; i++) n[i] = 1.0;
    return fmi3OK;
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n) {
    CHECK_INSTANCE();
    *n = CM_NUM_EVENT_INDICATORS;
    return fmi3OK;
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n) {
    CHECK_INSTANCE();
    *n = CM_NUM_STATES;
    return fmi3OK;
}
#else
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    NOT_OFFERED("fmi3UpdateDiscreteStates");
}
fmi3Status fmi3EnterEventMode(fmi3Instance instance) { NOT_OFFERED("fmi3EnterEventMode"); }
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) { NOT_OFFERED("fmi3EnterContinuousTimeMode"); }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    NOT_OFFERED("fmi3CompletedIntegratorStep");
}
fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) { NOT_OFFERED("fmi3SetTime"); }
fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx) {
    NOT_OFFERED("fmi3SetContinuousStates");
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[], size_t nx) {
    NOT_OFFERED("fmi3GetContinuousStateDerivatives");
}
fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 z[], size_t nz) {
    NOT_OFFERED("fmi3GetEventIndicators");
}
fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx) {
    NOT_OFFERED("fmi3GetContinuousStates");
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 n[], size_t nx) {
    NOT_OFFERED("fmi3GetNominalsOfContinuousStates");
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n) {
    NOT_OFFERED("fmi3GetNumberOfEventIndicators");
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n) {
    NOT_OFFERED("fmi3GetNumberOfContinuousStates");
}
#endif
fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    NOT_OFFERED("fmi3GetOutputDerivatives");
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    NOT_OFFERED("fmi3ActivateModelPartition");
}
